"""LiteBIRD-like passes: the precessing law's samples, and the beam fitted in the detector frame."""

from __future__ import annotations

import math
from importlib.resources import files

import numpy as np
import pytest

from beaminfer.config.scenario import load, with_overrides
from beaminfer.errors import ScenarioError
from beaminfer.geometry.precession import detector_axes
from beaminfer.simulate.mission import build_geometry
from beaminfer.simulate.passes import CHUNK_S, PassScanner, find_passes
from beaminfer.simulate.run import planet_transits, simulate_transit

SCENARIO = files("beaminfer") / "data" / "scenarios" / "litebird_jupiter.toml"


@pytest.fixture(scope="module")
def lb():
    sc = load(str(SCENARIO))
    geom = build_geometry(sc)
    found = planet_transits(sc, geom, "jupiter")
    return sc, geom, found


@pytest.fixture(scope="module")
def tod(lb):
    sc, geom, found = lb
    return simulate_transit(sc, geom, "jupiter", 1, found[0], sc.seed)


def test_kept_samples_are_exactly_those_in_the_patch(lb, tod):
    """Brute force over one day at the full rate: the chunk search misses no sample."""
    sc, geom, _ = lb
    scanner = PassScanner(sc, geom, "jupiter")
    rate = sc.scanning.sample_rate_hz
    day = np.arange(0, int(86400 * rate)) / rate
    h = math.radians(sc.scanning.patch_half_width_deg)
    hits = []
    for block in np.array_split(day, 40):
        x_d, y_d, z_d = scanner.frames(block)
        g, _ = geom.planet_direction("jupiter", geom.jd_start + block / 86400.0)
        x, y, z = (np.sum(g * v, -1) for v in (x_d, y_d, z_d))
        b = sc.beam
        m = (np.abs(x - b.x_star) <= h) & (np.abs(y - b.y_star) <= h) & (z > 0)
        hits.append(block[m])
    brute = np.concatenate(hits)
    t = tod["time_s"].values
    assert brute.size > 100
    kept = t[t < 86400.0]
    assert kept.size == brute.size
    np.testing.assert_allclose(kept, brute, atol=1e-6)
    # and the planet's direction cosines agree with the exact ephemeris there
    x_d, y_d, _ = scanner.frames(kept)
    g, _ = geom.planet_direction("jupiter", geom.jd_start + kept / 86400.0)
    # (to 2e-8 rad = 0.004 arcsec: the planet's direction is linear within a 10 s chunk)
    np.testing.assert_allclose(tod["x_t"].values[: kept.size], np.sum(g * x_d, -1), atol=2e-8)


def test_passes_and_crossing_angles_reported(tod):
    a = tod.attrs
    assert a["tod_frame"] == "detector" and a["spin_axis_law"] == "precessing"
    assert a["n_passes"] == np.unique(tod["ring"].values).size >= 20
    ang = np.asarray(a["crossing_angles_deg"])
    # the spin sweeps the sky along +-y_D; the precession tilts each pass by a few deg
    assert np.all(np.abs(np.abs(ang) - 90.0) < 10.0)
    assert np.ptp(ang) > 5.0


def test_detector_quaternion_moves_the_line_of_sight(lb):
    sc, geom, _ = lb
    # a detector 5 deg off the boresight along x_T: its axes are the boresight's rotated
    q = (0.0, math.sin(math.radians(2.5)), 0.0, math.cos(math.radians(2.5)))
    off = with_overrides(sc, beam={"detector_quat": q})
    t = np.linspace(0.0, 3600.0, 50)
    x0, y0, z0 = PassScanner(sc, geom, "jupiter").frames(t)
    _, _, z1 = PassScanner(off, geom, "jupiter").frames(t)
    np.testing.assert_allclose(np.degrees(np.arccos(np.sum(z0 * z1, -1))), 5.0, atol=1e-9)
    # the expected direction: z_D = cos 5 z_T + sin 5 x_T (a rotation about y_T)
    c, s = math.cos(math.radians(5.0)), math.sin(math.radians(5.0))
    np.testing.assert_allclose(z1, c * z0 + s * x0, atol=1e-12)
    # the identity quaternion leaves the boresight frame unchanged
    np.testing.assert_array_equal(detector_axes(x0, y0, z0, np.eye(3))[0], x0)


def test_precessing_law_refuses_what_it_does_not_model(lb):
    sc, _, _ = lb
    with pytest.raises(ScenarioError, match="f_knee_hz"):
        with_overrides(sc, noise={"f_knee_hz": 0.02})
    with pytest.raises(ScenarioError, match="unit quaternion"):
        with_overrides(sc, beam={"detector_quat": (0.0, 0.0, 0.5, 0.5)})
    with pytest.raises(ScenarioError, match="sampling"):
        with_overrides(sc, scanning={"sampling": "ring"})


def test_no_pass_outside_the_visibility(lb):
    sc, _, _ = lb
    # at opposition (2032-07-19, 0.6 deg from the anti-solar axis) Jupiter sits in the
    # unscanned cone |kappa - beta| = 5 deg about the anti-solar axis: the chunks the
    # search keeps (it allows for the motion within a chunk) hold no sample in the patch
    near = with_overrides(sc, mission={"start": "2032-07-18T12:00:00", "duration_days": 1.0})
    geom = build_geometry(near)
    h = math.radians(near.scanning.patch_half_width_deg)
    scanner = PassScanner(near, geom, "jupiter")
    for chunks in find_passes(near, geom, "jupiter"):
        assert scanner.sample_chunks(chunks, h)["t"].size == 0
    # while six weeks earlier (the scenario's start) the first day has hundreds
    far = PassScanner(sc, build_geometry(sc), "jupiter")
    first_day = far.near_chunks(h)
    first_day = first_day[first_day < 86400.0 / CHUNK_S]
    assert far.sample_chunks(first_day, h)["t"].size > 100


def test_beam_fitted_in_the_detector_frame_within_3_sd(tod):
    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel

    sc = load(str(SCENARIO))
    fit = fit_map(BeamModel("elliptical", [load_transit(tod)], priors=sc.priors))
    truth = {
        "sigma_arcmin": sc.beam.sigma_arcmin,
        "r": sc.beam.r,
        "eps_deg": sc.beam.eps_deg,
        "x_star": sc.beam.x_star,
        "y_star": sc.beam.y_star,
    }
    for name, value in truth.items():
        p = fit["params"][name]
        assert abs(p["value"] - value) < 3.0 * p["error"], (name, p, value)
    rk = fit["params"]["r_k_mk"]
    assert abs(rk["value"][0] - tod.attrs["true_r_k_mk"]) < 3.0 * rk["error"][0]
    lo, hi = fit["chi2_band"]
    assert lo < fit["chi2_dof"] < hi
    # psi is measured, not assumed: its error is a small fraction of a degree
    assert fit["params"]["eps_deg"]["error"] < 0.5


def test_a_rolled_detector_sees_the_passes_turned_and_its_own_psi(lb, tod):
    """A detector rolled by 40 deg about the line of sight: its passes cross 40 deg less
    from its x axis, and the beam's psi fitted in its own frame (within 3 sd of the truth)."""
    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel

    sc, geom, found = lb
    g = math.radians(40.0)
    rolled = with_overrides(
        sc, beam={"detector_quat": (0.0, 0.0, math.sin(g / 2), math.cos(g / 2)), "eps_deg": 75.0}
    )
    t2 = simulate_transit(
        rolled, geom, "jupiter", 1, planet_transits(rolled, geom, "jupiter")[0], 7
    )
    a1, a2 = (np.asarray(t.attrs["crossing_angles_deg"]) for t in (tod, t2))
    # the square patch turns with the frame, so the passes grazing its corners differ;
    # every pass's direction is one of the other frame's turned by 40 deg
    gap = np.abs((a2[:, None] - (a1[None, :] - 40.0) + 180.0) % 360.0 - 180.0)
    assert np.max(np.min(gap, axis=1)) < 1.0 and np.max(np.min(gap, axis=0)) < 1.0
    assert abs(np.median(a2) - (np.median(a1) - 40.0)) < 5.0
    fit = fit_map(BeamModel("elliptical", [load_transit(t2)], priors=rolled.priors))
    p = fit["params"]["eps_deg"]
    assert abs(p["value"] - 75.0) < 3.0 * p["error"], p
