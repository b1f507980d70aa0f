"""Files in litebird_sim's layout (``write_list_of_observations``, one observation per
file) and its pointing angles, written here from its documented format and formulas (no
litebird_sim code), for the ingest tests."""

from __future__ import annotations

import json
import math

import numpy as np

#: the observations' start (UTC)
EPOCH_UTC = "2026-03-01T00:00:00"
#: the detector's band centre (GHz)
FREQ_GHZ = 40.0
#: the white noise of the files' TOD (mK, Rayleigh-Jeans)
SIGMA_MK = 0.2


def litebird_angles(q):
    """theta, phi, psi of litebird_sim's compute_pointing_and_orientation (its formulas)."""
    from beaminfer.ingest.quaternions import axes

    ox, _, v = axes(q)
    theta = np.arctan2(np.hypot(v[:, 0], v[:, 1]), v[:, 2])
    phi = np.arctan2(v[:, 1], v[:, 0])
    cos_psi = -np.sin(phi) * ox[:, 0] + np.cos(phi) * ox[:, 1]
    sin_psi = (
        -np.cos(theta) * np.cos(phi) * ox[:, 0]
        - np.cos(theta) * np.sin(phi) * ox[:, 1]
        + np.sin(theta) * ox[:, 2]
    )
    return theta, phi, np.arctan2(sin_psi, cos_psi)


def litebird_file(path, r, *, with_pointings: bool, epoch_utc: str = EPOCH_UTC):
    """A file in write_list_of_observations' layout (litebird_sim io.write_one_observation)."""
    import h5py
    from astropy.time import Time

    from beaminfer.ingest.quaternions import multiply
    from beaminfer.ingest.units import cmb_to_rj

    det_q = np.array([np.sin(0.05), 0.0, 0.0, np.cos(0.05)])  # detector -> boresight
    conj = det_q * [-1, -1, -1, 1]
    bore = multiply(r["q"], conj)  # bore2ecliptic, one per sample
    to_k_cmb = 1e-3 / cmb_to_rj(FREQ_GHZ)
    rate = 1.0
    net = SIGMA_MK * to_k_cmb * 1e6 / math.sqrt(rate)
    dets = [{"name": "000_000_003_QA_040_T", "bandcenter_ghz": FREQ_GHZ, "net_ukrts": net},
            {"name": "other", "bandcenter_ghz": FREQ_GHZ, "net_ukrts": net}]  # fmt: skip
    flags = np.zeros(r["t"].size, np.uint32)
    flags[10:20] = 4
    with h5py.File(path, "w") as f:
        bq = f.create_dataset("pointing_provider_rot_quaternion", data=bore)
        bq.attrs["start_time"] = str(Time(epoch_utc, scale="utc"))
        bq.attrs["sampling_rate_hz"] = rate
        for i in range(2):
            f.create_dataset(f"rot_quaternion_{i:04d}", data=det_q[None, :])
        tod = f.create_dataset("tod", data=np.stack([r["signal_mk"] * to_k_cmb] * 2))
        tod.attrs["start_time"] = Time(epoch_utc, scale="utc").to_value("mjd", subfmt="bytes")
        tod.attrs["mjd_time"] = True
        tod.attrs["sampling_rate_hz"] = rate
        tod.attrs["detectors"] = json.dumps(dets)
        tod.attrs["units"] = "K_CMB"
        if with_pointings:
            ang = np.stack(litebird_angles(r["q"]), axis=-1)
            f.create_dataset("pointings", data=np.stack([ang, ang]))
        y = flags[1:] != flags[:-1]
        idx = np.append(np.where(y), flags.size - 1)
        f.create_dataset("flags_0000", data=np.array([np.diff(np.append(-1, idx)), flags[idx]]))
    return path
