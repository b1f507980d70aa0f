"""The published planet temperatures and the budget's independent sources (issue 21).

- ``constants.PUBLISHED_TB``: the records and their look-up, with the unverified ones
  flagged as such.
- The budget's Monte Carlo: every independent source (calibration per channel or per
  radiometer, sidelobe fraction, radii, distance, Saturn's ring brightness) gets its own
  quasi-random dimension, so their variances add up to the total; a ring stream that
  shared the calibration's dimension made the residual ~ +-0.4 % of T_b (|r| = 0.75).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.constants import PUBLISHED_RING_TB, PUBLISHED_TB, SATURN_RING_TB_K, published_tb
from beaminfer.errors import ScenarioError
from beaminfer.products.budget import BeamDraws, tb_budget


def test_published_tb_records():
    jup = published_tb("Jupiter", 30)
    assert (jup.t_b_k, jup.err_k, jup.verified) == (144.9, 0.2, True)
    assert "Maris et al. 2021" in jup.source
    assert published_tb("saturn", 70.0).t_b_k == 150.2
    for key, rec in PUBLISHED_TB.items():
        assert key == (rec.planet, rec.freq_ghz)
        # a value without a stored primary source says so and has no invented error
        assert rec.verified or (rec.err_k is None and "NOT read" in rec.source)
    wmap = published_tb("jupiter", 41, source="wmap")
    assert not wmap.verified and wmap.freq_eff_ghz == pytest.approx(40.92)
    with pytest.raises(ScenarioError, match="bands with a value: \\[30.0, 44.0, 70.0\\]"):
        published_tb("jupiter", 33)
    # the ring model the budget uses covers the rings Planck-LFI measured
    for f, rec in PUBLISHED_RING_TB.items():
        mu, sd = SATURN_RING_TB_K[f]
        assert abs(rec.t_b_k - mu) <= 2 * sd


def _saturn_draws(radiometer: str, seed: int) -> BeamDraws:
    rng = np.random.default_rng(seed)
    n = 4000
    return BeamDraws(
        14.0 * np.exp(1e-3 * rng.standard_normal(n)),
        3.3 * np.exp(3e-3 * rng.standard_normal((n, 2))),
        (f"{radiometer} Saturn I", f"{radiometer} Saturn II"),
        ("saturn", "saturn"),
        (1.3e9, 1.25e9),
        disc="projected",
        meta={"rings": True},
        sub_latitude_deg=(-20.0, -12.0),
        radiometers=(radiometer,) * 2,
    )


def test_independent_sources_add_up_with_rings_and_radiometers():
    draws = [_saturn_draws(r, i) for i, r in enumerate(("LFI27M", "LFI28M"))]
    cal = {}
    for scope in ("channel", "radiometer"):
        res = tb_budget(
            draws,
            calibration=0.0035,
            calibration_scope=scope,
            sidelobe_fraction=0.0083,
            same_tb=True,
            presets=(),
            n_mc=1 << 16,
        )
        rows = {r["source"]: r for r in res["targets"][-1]["rows"]}
        parts = ("beam", "calibration", "sidelobe", "radii", "distance", "rings")
        assert all(rows[p]["sigma_pct"] > 0 for p in parts)
        quad = math.sqrt(sum(rows[p]["sigma_pct"] ** 2 for p in parts))
        assert rows["total"]["sigma_pct"] == pytest.approx(quad, rel=0.02), scope
        assert abs(rows["residual"]["share"]) < 0.03, scope
        cal[scope] = rows["calibration"]["sigma_pct"]
    # T_disc = (c T_eff A - T_ring R) / (A - H): the ring term amplifies the calibration's
    # 0.35 % by T_eff A / (T_eff A - T_ring R) > 1; two radiometers' own errors average to
    # 1/sqrt(2) of the channel-wide one
    assert cal["channel"] > 0.35
    assert cal["radiometer"] / cal["channel"] == pytest.approx(1 / math.sqrt(2), rel=0.03)


def test_ringed_transits_at_different_openings_combine_consistently():
    """Two Saturn transits made with rings at B = -20 and -3 deg from one T_disc: each
    transit's T_eff differs by 5 % (the rings hide 11 % and 2 % of the disc), their disc T_b
    agree, so the combination recovers T_disc and raises no disagreement."""
    from beaminfer.instrument.planet_disc import disc_area_km2, saturn_ring_areas_km2

    t_disc, t_ring, sig = 140.0, SATURN_RING_TB_K[30.0][0], 14.0
    omega = 2 * math.pi * (sig * math.pi / 10800) ** 2  # plane: the draws carry no centre
    b_deg, dist = (-20.0, -3.0), (1.3e9, 1.25e9)
    rk = []
    for b, d in zip(b_deg, dist, strict=True):
        area = disc_area_km2("saturn", "projected", math.radians(b))
        hid, ring = saturn_ring_areas_km2(math.radians(b))
        rk.append(1e3 * (t_disc * (area - hid) + t_ring * ring) / (d**2 * omega))
    rng = np.random.default_rng(3)
    n = 4000
    draws = BeamDraws(
        sig * np.exp(1e-5 * rng.standard_normal(n)),
        np.array(rk) * np.exp(2e-3 * rng.standard_normal((n, 2))),
        ("Saturn I", "Saturn II"),
        ("saturn", "saturn"),
        dist,
        disc="projected",
        meta={"rings": True},
        sub_latitude_deg=b_deg,
    )
    res = tb_budget([draws], sidelobe_fraction=0.0, same_tb=True, presets=(), n_mc=1 << 12, seed=1)
    each = [t["t_b_k"]["central"] for t in res["targets"][:2]]
    assert each == pytest.approx([t_disc, t_disc], rel=3e-3)
    comb = res["targets"][-1]
    assert comb["t_b_k"]["central"] == pytest.approx(t_disc, rel=2e-3)
    assert comb["consistency"]["p_value"] > 0.01
    assert not any("disagree" in note for note in res["notes"])


def test_comparison_scenarios_take_each_radiometer(models_dir):
    """The planck2015 scenarios load, and benchmarks/planet_comparison.py gives each
    radiometer its focal-plane beam, centre, noise and the band's published T_b."""
    import importlib.util

    from beaminfer.config import focalplane
    from beaminfer.config.scenario import load

    path = models_dir.parent / "benchmarks" / "planet_comparison.py"
    spec = importlib.util.spec_from_file_location("planet_comparison", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    dets = {d.name: d for d in focalplane.load(bench.FOCAL_PLANE).detectors}
    for planet in ("jupiter", "saturn"):
        base = load(models_dir / f"planck2015_{planet}_30ghz.toml")
        assert base.targets.brightness_k(planet) == published_tb(planet, 30).t_b_k
        assert base.targets.rings == (planet == "saturn")
        for channel, names in bench.ORDER.items():
            det = dets[names[0]]
            sc = bench.detector_scenario(base, det, planet, channel, 7)
            assert sc.beam.sigma_arcmin == pytest.approx(det.beam_sigma_arcmin)
            assert (sc.beam.x_star, sc.beam.y_star) == pytest.approx(det.centre)
            assert sc.noise.net_uk_sqrt_s == det.net_uk_sqrt_s
            assert sc.targets.brightness_k(planet) == published_tb(planet, channel).t_b_k
            assert sc.scanning.sample_rate_hz == pytest.approx(det.sample_rate_hz, rel=1e-3)
