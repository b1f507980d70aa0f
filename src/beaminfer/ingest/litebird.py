"""litebird_sim's HDF5 observations (``write_list_of_observations``), read with h5py.

The layout (litebird_sim ``io.write_one_observation``): the TOD ``tod`` (n_det, n) with
attributes ``start_time`` (MJD text when ``mjd_time``, else seconds), ``sampling_rate_hz``,
``units`` ("K_CMB", ...) and ``detectors`` (JSON: ``name``, ``bandcenter_ghz``,
``net_ukrts``, ...); the boresight-to-ecliptic quaternions
``pointing_provider_rot_quaternion`` (m, 4; attributes ``start_time``, ``sampling_rate_hz``)
and each detector's detector-to-boresight quaternion ``rot_quaternion_NNNN``; optionally
the full pointings ``pointings`` (n_det, n, 3: theta, phi, psi) and run-length-encoded
flags ``flags_NNNN`` (2, runs: lengths, values). The detector's pointing is
bore2ecliptic * det2bore, spherically interpolated to the sample times (as litebird_sim's
``PointingProvider`` does), or the stored angles when present.

litebird_sim does not store the spacecraft's position: an optional dataset
``spacecraft_position_km`` (n, 3; barycentric ecliptic, km, at the sample times; beaminfer's
extension, written by scripts/make_litebird_sample.py) is used when present, else
beaminfer's L2 model. Times are taken as UTC (litebird_sim's default for astropy times).
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from beaminfer.constants import SECONDS_PER_DAY
from beaminfer.errors import BeamInferError
from beaminfer.formats import columns
from beaminfer.formats.files import sha256_file
from beaminfer.formats.names import safe_name
from beaminfer.ingest import quaternions as quat
from beaminfer.ingest.external import ExternalTOD
from beaminfer.ingest.timescale import epoch_jd_tdb, to_jd_tdb
from beaminfer.ingest.units import to_mk_rj_factor


def _rle_decompress(runs: np.ndarray, n: int) -> np.ndarray:
    runs = np.asarray(runs)
    if runs.ndim != 2 or runs.shape[0] != 2 or runs.dtype.kind not in "biu":
        raise BeamInferError(f"flags: run-length pairs of shape {runs.shape}, expected (2, runs)")
    if np.any(runs[0] < 0):
        raise BeamInferError("flags: a negative run length")
    out = np.repeat(runs[1], runs[0].astype(np.int64))
    if out.size != n:
        raise BeamInferError(f"flags: {out.size} run-length-decoded flags for {n} samples")
    return out


def _epoch(attrs, where: str):
    raw = attrs.get("start_time")
    if raw is None:
        raise BeamInferError(f"{where}: dataset 'tod' has no 'start_time' attribute")
    if isinstance(raw, bytes):
        raw = raw.decode()
    if bool(attrs.get("mjd_time", False)):
        return float(raw)
    if isinstance(raw, str):
        return raw
    raise BeamInferError(
        f"{where}: 'start_time' is a bare number of seconds ({raw}), not a date: beaminfer "
        "needs absolute times for the ephemeris"
    )


def _quaternion_times(ds, jd_epoch: float, time_scale: str, where: str) -> np.ndarray:
    """TDB Julian dates of the knots of a litebird_sim RotQuaternion dataset."""
    n = ds.shape[0]
    rate = ds.attrs.get("sampling_rate_hz")
    start = ds.attrs.get("start_time")
    if n == 1 or rate is None:
        return np.full(n, jd_epoch)
    rate = columns.number(rate, f"{ds.name}.sampling_rate_hz", where, minimum=0.0)
    if isinstance(start, bytes):
        start = start.decode()
    jd0 = epoch_jd_tdb(start, time_scale, where) if isinstance(start, str) else jd_epoch
    return jd0 + np.arange(n) / float(rate) / SECONDS_PER_DAY


def _detector_quaternions(f, index: int, jd: np.ndarray, time_scale: str, where: str):
    if "pointing_provider_rot_quaternion" not in f or f"rot_quaternion_{index:04d}" not in f:
        return None
    bore = f["pointing_provider_rot_quaternion"]
    det = f[f"rot_quaternion_{index:04d}"]
    jd0 = float(jd[0])
    t_bore = _quaternion_times(bore, jd0, time_scale, where)
    q_bore = columns.column(bore[()], bore.name, where, width=4)
    if q_bore.shape[0] == 1:
        q_bore_s = np.broadcast_to(q_bore, (jd.size, 4))
    else:
        if jd[0] < t_bore[0] - 1e-9 or jd[-1] > t_bore[-1] + 1e-9:
            raise BeamInferError(f"{where}: the boresight quaternions do not cover the TOD")
        q_bore_s = quat.slerp(t_bore, q_bore, np.clip(jd, t_bore[0], t_bore[-1]))
    q_det = columns.column(det[()], det.name, where, width=4)
    if q_det.shape[0] == 1:
        q_det_s = np.broadcast_to(q_det, (jd.size, 4))
    else:
        t_det = _quaternion_times(det, jd0, time_scale, where)
        q_det_s = quat.slerp(t_det, q_det, np.clip(jd, t_det[0], t_det[-1]))
    return quat.normalise(quat.multiply(q_bore_s, q_det_s))


def read_litebird(path, detector: str, *, time_scale: str = "UTC") -> ExternalTOD:
    """Read one detector of a litebird_sim observation file (module docstring).

    Parameters
    ----------
    path : path-like
        The HDF5 file.
    detector : str
        The detector's name (``detectors[i].name``).
    time_scale : str
        The scale of the file's times (litebird_sim: UTC unless its Time objects say
        otherwise).

    Returns
    -------
    ExternalTOD
    """
    p = Path(path)
    where = str(p)
    if not p.is_file():
        raise BeamInferError(f"input file not found: {p}")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise BeamInferError(f"{p}: not a readable HDF5 file ({exc})") from None
    with f:
        if "tod" not in f:
            raise BeamInferError(f"{p}: no dataset 'tod' (not a litebird_sim observation file)")
        tod = f["tod"]
        if tod.ndim != 2:
            raise BeamInferError(f"{p}: dataset 'tod' has shape {tod.shape}, expected (n_det, n)")
        try:
            dets = json.loads(tod.attrs["detectors"])
        except (KeyError, ValueError, TypeError):
            raise BeamInferError(f"{p}: dataset 'tod' has no readable 'detectors'") from None
        if not isinstance(dets, list) or not all(isinstance(d, dict) for d in dets):
            raise BeamInferError(f"{p}: 'detectors' of dataset 'tod' is not a list of tables")
        if len(dets) != tod.shape[0]:
            raise BeamInferError(
                f"{p}: 'detectors' lists {len(dets)} detectors, dataset 'tod' holds {tod.shape[0]}"
            )
        names = [str(d.get("name", "")) for d in dets]
        if detector not in names:
            raise BeamInferError(f"{p}: detector {detector!r} not in the file ({names})")
        i = names.index(detector)
        info = dets[i]
        safe_name(detector, f"{p}: detector name")
        n = tod.shape[1]
        if n == 0:
            raise BeamInferError(f"{p}: dataset 'tod' holds no samples")
        if "sampling_rate_hz" not in tod.attrs:
            raise BeamInferError(f"{p}: dataset 'tod' has no 'sampling_rate_hz' attribute")
        rate = columns.number(
            tod.attrs["sampling_rate_hz"], "tod.sampling_rate_hz", where, minimum=0.0
        )
        epoch = _epoch(tod.attrs, where)
        t_s = np.arange(n) / rate
        jd, jd0 = to_jd_tdb(epoch, time_scale, t_s, where)
        unit = tod.attrs.get("units", "")
        unit = unit.decode() if isinstance(unit, bytes) else str(unit)
        unit = unit.removeprefix("Units.")
        freq = info.get("bandcenter_ghz")
        if freq is not None:
            freq = columns.number(freq, "detectors.bandcenter_ghz", where, minimum=0.0)
        factor = to_mk_rj_factor(unit, freq, where)
        signal = columns.column(tod[i], "tod", where, length=n, finite=False) * factor
        if "pointings" in f:
            pts = f["pointings"]
            if pts.ndim != 3 or pts.shape[0] != tod.shape[0] or pts.shape[2] != 3:
                raise BeamInferError(
                    f"{p}: dataset 'pointings' has shape {pts.shape}, expected "
                    f"({tod.shape[0]}, {n}, 3)"
                )
            ang = columns.column(pts[i], "pointings", where, length=n, width=3)
            q = quat.from_angles(ang[:, 0], ang[:, 1], ang[:, 2])
            pointing = "pointings (theta, phi, psi)"
        else:
            q = _detector_quaternions(f, i, jd, time_scale, where)
            pointing = "quaternions (bore2ecliptic * det2bore, slerp)"
        if q is None:
            raise BeamInferError(
                f"{p}: no pointing: neither 'pointings' nor the quaternions "
                "'pointing_provider_rot_quaternion' and 'rot_quaternion_NNNN'"
            )
        flags = np.zeros(n, np.uint8)
        if not np.all(np.isfinite(q)):
            raise BeamInferError(f"{p}: the pointing of {detector!r} holds NaN/inf values")
        if f"flags_{i:04d}" in f:
            flags = (_rle_decompress(np.asarray(f[f"flags_{i:04d}"]), n) != 0).astype(np.uint8)
        if "global_flags" in f:
            flags |= (_rle_decompress(np.asarray(f["global_flags"]), n) != 0).astype(np.uint8)
        from beaminfer.ingest.generic import flag_nonfinite

        flags = flag_nonfinite(signal, flags, "tod", where)
        pos = pos_jd = None
        if "spacecraft_position_km" in f:
            sc = f["spacecraft_position_km"]
            km = columns.unit_factor(sc.attrs.get("units"), "distance_km", where, sc.name)
            pos = columns.column(sc[()], "spacecraft_position_km", where, width=3) * km
            if pos.shape[0] < 1:
                raise BeamInferError(f"{p}: dataset 'spacecraft_position_km' is empty")
            if pos.shape[0] != n:
                pos_jd = _quaternion_times(sc, float(jd[0]), time_scale, where)
        if not info.get("net_ukrts"):
            raise BeamInferError(f"{p}: detector {detector!r} has no white-noise level (net_ukrts)")
        net = columns.number(info["net_ukrts"], "detectors.net_ukrts", where, minimum=0.0)
        # NET in uK sqrt(s), thermodynamic: per-sample rms = NET sqrt(rate)
        sigma_k_cmb = net * 1e-6 * np.sqrt(rate)
        sigma = sigma_k_cmb * to_mk_rj_factor("K_CMB", freq, where)
    return ExternalTOD(
        source=where,
        detector=detector,
        jd_tdb=jd,
        jd_epoch_tdb=jd0,
        time_s=t_s,
        quat=q,
        signal_mk=signal,
        flags=flags,
        noise_sigma_mk=float(sigma),
        sc_pos_km=pos,
        sc_jd_tdb=pos_jd,
        light_time=True,
        aberration=True,
        sample_rate_hz=rate,
        time_epoch=epoch,
        time_scale=time_scale,
        fwhm_arcmin=float(info.get("fwhm_arcmin", 0.0) or 0.0),
        provenance={
            "import_format": "litebird_sim",
            "import_source": p.name,
            "import_source_sha256": sha256_file(p),
            "import_detector": detector,
            "import_pointing_frame": "ecliptic",
            "import_pointing": pointing,
            "import_time_scale": time_scale,
            "import_time_epoch": str(epoch),
            "import_signal_unit": unit,
            "import_unit_factor_to_mk_rj": factor,
            "import_frequency_ghz": float(freq) if freq else "",
            "import_noise": "net_ukrts sqrt(sampling_rate_hz), K_CMB",
            "import_spacecraft": "file" if pos is not None else "beaminfer L2 model",
        },
    )
