"""Make tests/data/litebird_jupiter.h5 with litebird_sim: Jupiter through an elliptical Gaussian.

Runs under an environment with litebird_sim installed (not a beaminfer dependency; made
with litebird_sim 0.18.0 in its own virtual environment:
``python3 -m venv /tmp/lbs && /tmp/lbs/bin/pip install litebird_sim==0.18.0``), then
``/tmp/lbs/bin/python scripts/make_litebird_sample.py [OUT.h5]``. It imports nothing from
beaminfer.

litebird_sim's own machinery makes the observation: its spinning scanning strategy
(LiteBIRD's: spin axis 45 deg from the anti-solar direction precessing in 192.348 min,
boresight 50 deg from it, 20 min spin), its bundled IMO offline, a detector off the
boresight by its detector quaternion, ``prepare_pointings``/``get_pointings`` and its L2
orbit (``SpacecraftOrbit``, Lissajous included, ``spacecraft_pos_and_vel``). Jupiter's
apparent direction is astropy's ephemeris (litebird_sim's) seen from that orbit, with
light time and first-order aberration; its direction cosines in the detector frame
(litebird_sim's (theta, phi, psi) convention) go through an elliptical Gaussian beam, the
signal is converted to K_CMB at the detector frequency and white noise of the detector's
NET is added. ``write_list_of_observations`` writes the file; two beaminfer extras are
appended: ``spacecraft_position_km`` (the orbit every 60 s, barycentric ecliptic, with
``start_time`` and ``sampling_rate_hz``: litebird_sim does not store it) and, for the
samples in a 4.15 deg patch, ``reference_index`` and ``reference_angle_rad``, Jupiter's
angle from the detector axis computed here. The truth is the ``beaminfer_truth`` JSON
attribute.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import astropy.time
import astropy.units as u
import h5py
import litebird_sim as lbs
import numpy as np
from astropy.coordinates import ICRS, BarycentricMeanEcliptic, get_body_barycentric

START_UTC = "2026-03-01T00:00:00"
DAYS = 8.0
RATE_HZ = 1.0
FREQ_GHZ = 40.0
BEAM = {"sigma_arcmin": 30.0, "r": 1.2, "eps_deg": 30.0, "x_star": 0.0, "y_star": 0.0}
T_B_K = 150.0
SIGMA_MK_RJ = 0.05
C_KM_S = 299792.458
PATCH_RAD = math.radians(4.15)


def cmb_to_rj(freq_ghz: float) -> float:
    """dT_RJ/dT_CMB = x^2 e^x / (e^x - 1)^2, x = h nu / (k T_CMB)."""
    x = 6.62607015e-34 * freq_ghz * 1e9 / (1.380649e-23 * 2.7255)
    return x * x * math.exp(x) / math.expm1(x) ** 2


def jupiter_from(times: astropy.time.Time, sc_km: np.ndarray, sc_v: np.ndarray):
    """Unit apparent direction and distance of Jupiter (ecliptic), light time, aberration."""

    def ecl(t):
        p = get_body_barycentric("jupiter", t)
        c = ICRS(p).transform_to(BarycentricMeanEcliptic()).cartesian
        return np.stack([c.x.to_value(u.km), c.y.to_value(u.km), c.z.to_value(u.km)], -1)

    rel = ecl(times) - sc_km
    for _ in range(3):
        d = np.linalg.norm(rel, axis=-1)
        rel = ecl(times - d * u.s / C_KM_S) - sc_km
    d = np.linalg.norm(rel, axis=-1)
    g = rel / d[:, None]
    beta = sc_v / C_KM_S
    g = g + beta - g * np.sum(g * beta, -1, keepdims=True)
    return g / np.linalg.norm(g, axis=-1, keepdims=True), d


def detector_axes(theta, phi, psi):
    """litebird_sim's convention: z from (theta, phi), x = cos psi East + sin psi North."""
    z = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    east = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], -1)
    north = np.stack(
        [-np.cos(theta) * np.cos(phi), -np.cos(theta) * np.sin(phi), np.sin(theta)], -1
    )
    x = np.cos(psi)[:, None] * east + np.sin(psi)[:, None] * north
    return x, np.cross(z, x), z


def beam(x, y):
    """Elliptical Gaussian (beaminfer's Eq. 1) of BEAM."""
    s = math.radians(BEAM["sigma_arcmin"] / 60.0)
    sp, sm = s * math.sqrt(BEAM["r"]), s / math.sqrt(BEAM["r"])
    e = math.radians(BEAM["eps_deg"])
    du, dv = x - BEAM["x_star"], y - BEAM["y_star"]
    a, b = math.cos(e) * du + math.sin(e) * dv, -math.sin(e) * du + math.cos(e) * dv
    return np.exp(-0.5 * (a * a / sp**2 + b * b / sm**2)), 2 * math.pi * sp * sm


def main(out: Path) -> None:
    """Simulate and write the sample file."""
    start = astropy.time.Time(START_UTC, scale="utc")
    with tempfile.TemporaryDirectory() as tmp:
        imo = lbs.Imo(flatfile_location=lbs.PTEP_IMO_LOCATION)
        sim = lbs.Simulation(
            start_time=start, duration_s=DAYS * 86400.0, random_seed=19, imo=imo, base_path=tmp
        )
        sim.set_scanning_strategy(
            lbs.SpinningScanningStrategy(
                spin_sun_angle_rad=np.deg2rad(45.0),
                precession_rate_hz=1.0 / (192.348 * 60.0),
                spin_rate_hz=1.0 / (20.0 * 60.0),
            ),
            delta_time_s=60.0,
        )
        sim.set_instrument(
            lbs.InstrumentInfo(name="lft_demo", spin_boresight_angle_rad=np.deg2rad(50.0))
        )
        off = np.deg2rad(2.0) / 2  # the detector 2 deg off the boresight
        to_k_cmb = 1e-3 / cmb_to_rj(FREQ_GHZ)
        net = SIGMA_MK_RJ * to_k_cmb * 1e6 / math.sqrt(RATE_HZ)  # uK_CMB sqrt(s)
        det = lbs.DetectorInfo(
            name="L1-040_demo",
            sampling_rate_hz=RATE_HZ,
            bandcenter_ghz=FREQ_GHZ,
            net_ukrts=net,
            fwhm_arcmin=BEAM["sigma_arcmin"] * 2.3548,
            quat=lbs.RotQuaternion(quats=np.array([[np.sin(off), 0.0, 0.0, np.cos(off)]])),
        )
        (obs,) = sim.create_observations(
            detectors=[det],
            tods=[
                lbs.TodDescription(
                    name="tod", dtype=np.float32, description="Jupiter", units=lbs.Units.K_CMB
                )
            ],
        )
        sim.prepare_pointings()
        pointings, _ = obs.get_pointings("all")
        theta, phi, psi = (pointings[0, :, k] for k in range(3))
        n = theta.size
        orbit = lbs.SpacecraftOrbit(start)
        pv = lbs.spacecraft_pos_and_vel(orbit, obs, delta_time_s=60.0)
        m = pv.positions_km.shape[0]
        t_knots = np.arange(m) * 60.0
        t = np.arange(n) / RATE_HZ
        # the barycentric velocity: litebird_sim's velocities_km_s add the Sun's motion
        # with respect to the CMB (for the dipole), which is no aberration of a planet
        v_bary = np.gradient(pv.positions_km, 60.0, axis=0)
        g_k, d_k = jupiter_from(start + t_knots * u.s, pv.positions_km, v_bary)
        # on the 60 s knots, then linear in time (error < 1e-9 rad)
        g = np.stack([np.interp(t, t_knots, g_k[:, k]) for k in range(3)], -1)
        g /= np.linalg.norm(g, axis=-1, keepdims=True)
        d = np.interp(t, t_knots, d_k)
        xa, ya, za = detector_axes(theta, phi, psi)
        x, y, z = (np.sum(g * a, -1) for a in (xa, ya, za))
        inside = np.flatnonzero((np.abs(x) <= PATCH_RAD) & (np.abs(y) <= PATCH_RAD) & (z > 0))
        area = math.pi * 71492.0 * 66854.0
        resp, omega = beam(x, y)
        signal_k_rj = T_B_K * area / d**2 * resp / omega
        rng = np.random.default_rng(19)
        obs.tod[0] = (
            signal_k_rj * 1e3 * to_k_cmb + rng.normal(0.0, SIGMA_MK_RJ * to_k_cmb, n)
        ).astype(np.float32)
        print(f"{n} samples, {inside.size} in the patch, peak response {resp[inside].max():.3f}")
        (written,) = lbs.write_list_of_observations(
            observations=[obs], path=tmp, gzip_compression=True, tod_dtype=np.float16
        )
        with h5py.File(written, "a") as f:
            ds = f.create_dataset("spacecraft_position_km", data=pv.positions_km)
            ds.attrs["start_time"] = str(start)
            ds.attrs["sampling_rate_hz"] = 1.0 / 60.0
            f.create_dataset("reference_index", data=inside.astype(np.int64))
            angle = np.arccos(np.clip(np.sum(g[inside] * za[inside], -1), -1, 1))
            f.create_dataset("reference_angle_rad", data=angle)
            truth = {**BEAM, "t_b_k": T_B_K, "area_km2": area, "omega_sr": omega,
                     "sigma_mk_rj": SIGMA_MK_RJ, "litebird_sim": lbs.__version__}  # fmt: skip
            f.attrs["beaminfer_truth"] = json.dumps(truth)
        out.parent.mkdir(parents=True, exist_ok=True)
        Path(written).replace(out)
    print(out, f"{out.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("tests/data/litebird_jupiter.h5"))
