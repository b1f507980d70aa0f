"""The transit simulator against the paper's Table 1 and analytic expectations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr
from helpers import MODELS, simulate_one

from beaminfer.constants import RAD_PER_ARCMIN

# Burigana et al. (2000), Table 1: r_k (mK) for T_b = 152 K (Jupiter), 133 K (Saturn)
TABLE1_RK = {
    ("jupiter", 1): 35.8297,
    ("jupiter", 2): 35.4743,
    ("saturn", 1): 7.8543,
    ("saturn", 2): 7.8229,
}


@pytest.fixture(scope="module")
def paper_tods(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    paths = simulate_one(MODELS / "paper_elliptical.toml", out)
    return {
        (ds.attrs["planet"], int(ds.attrs["transit_number"])): ds
        for ds in (xr.load_dataset(p) for p in paths)
    }


def test_two_transits_per_planet_per_year(paper_geometry):
    from beaminfer.simulate.transits import find_transits

    for planet in ("jupiter", "saturn"):
        tr = find_transits(paper_geometry, planet, -5.76035e-2, math.radians(4.15))
        assert len(tr) == 2


@pytest.mark.parametrize("key", list(TABLE1_RK))
def test_r_k_matches_table1(paper_tods, key):
    # The paper normalises by the plane integral 2 pi sigma_+ sigma_-; the simulator by the
    # beam's solid angle on the sphere, larger by <1/z> ~ 1/z* = 1.00483 at the design
    # centre, so its r_k are lower by that factor (Jupiter I: 35.63 mK, 35.80 with the
    # plane integral, vs the paper's 35.83). The 15 % tolerance is the one this test has
    # always had (the mission start is fitted to Table 1, docs/scenarios.md), not loosened.
    a = paper_tods[key].attrs
    rk = a["true_r_k_mk"]
    assert a["omega_main_sr"] / a["omega_main_plane_sr"] == pytest.approx(1.00483, abs=5e-5)
    assert abs(rk / TABLE1_RK[key] - 1) < 0.15
    # the peak signal of the transit is the r_k of its distance
    assert paper_tods[key].signal_mk.max() <= 1.05 * rk


def test_signal_normalised_by_the_sphere_solid_angle(paper_tods):
    """r_k = T_b A / <d>^2 (1 - f_sl) / Omega, Omega the beam's integral on the sphere,
    here by direct quadrature of its response J / z (not the closed form)."""
    from beaminfer.instrument.beams import GaussianBeam
    from beaminfer.instrument.solid_angle import sphere_solid_angle_sr

    a = paper_tods[("jupiter", 1)].attrs
    beam = GaussianBeam(
        a["true_sigma_arcmin"], a["true_r"], a["true_eps_deg"], a["true_x_star"], a["true_y_star"]
    )
    sphere, plane = sphere_solid_angle_sr(beam.response, beam.x_star, beam.y_star, 0.06, 601)
    assert plane == pytest.approx(beam.omega_main_sr, rel=1e-9)
    expect = 1e3 * a["t_b_k"] * a["disc_area_km2"] / a["mean_distance_km"] ** 2 / sphere
    assert a["true_r_k_mk"] == pytest.approx(expect * (1 - a["sidelobe_fraction"]), rel=1e-8)
    assert a["omega_main_sr"] == pytest.approx(sphere, rel=1e-8)


def test_transit_forms_the_paper_beam_map(paper_tods):
    ds = paper_tods[("jupiter", 1)]
    n_rings = np.unique(ds.ring).size
    assert 80 <= n_rings <= 130  # "a few (~100) chunks"
    assert 7e3 <= ds.sizes["sample"] <= 1.5e4  # "~10^4 samplings"
    width_x = math.degrees(np.ptp(ds.x_t.values))
    width_y = math.degrees(np.ptp(ds.y_t.values))
    assert 8.0 < width_x <= 8.31 and 8.0 < width_y <= 8.31  # 8.3 x 8.3 deg
    # the rings are contiguous pointing periods, each an arc along y_T
    assert np.all(np.diff(np.unique(ds.ring)) == 1)


def test_white_noise_rms(paper_tods):
    ds = paper_tods[("jupiter", 1)]
    rms = float(np.std(ds.noise_mk))
    assert abs(rms / 0.17 - 1) < 0.02
    np.testing.assert_allclose(ds.total_mk, ds.signal_mk + ds.noise_mk)


def test_distance_correction_per_sample(paper_tods):
    ds = paper_tods[("saturn", 1)]
    d = ds.distance_km.values
    assert np.ptp(d) / d.mean() > 1e-4  # the distance does vary across a transit
    j = ds.signal_mk.values / ds.attrs["true_r_k_mk"] * (d / ds.attrs["mean_distance_km"]) ** 2
    from beaminfer.instrument.beams import GaussianBeam

    b = GaussianBeam(14.01381, 1.3, 0.0)
    np.testing.assert_allclose(j, b.response(ds.x_t.values, ds.y_t.values), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("smearing", [False, True])
def test_smearing_widens_the_along_scan_beam(tmp_path, smearing):
    step = 20.0  # arcmin: large enough that sqrt(sigma^2 + step^2/12) differs by 8 %
    paths = simulate_one(
        MODELS / "paper_jupiter1_circular.toml",
        tmp_path,
        scanning={"sample_step_arcmin": step},
        systematics={"smearing": smearing, "smearing_oversample": 15},
        noise={"white_sigma_mk": 0.0},
    )
    ds = xr.load_dataset(paths[0])
    # the ring closest to the beam centre; its arc runs along y_T
    ring = ds.ring.values[np.argmax(ds.signal_mk.values)]
    sel = ds.ring.values == ring
    y, s = ds.y_t.values[sel], ds.signal_mk.values[sel]
    mean = np.sum(s * y) / np.sum(s)
    width = math.sqrt(np.sum(s * (y - mean) ** 2) / np.sum(s)) / RAD_PER_ARCMIN
    theta_s = float(np.median(np.abs(ds.smear_y.values[sel]))) / RAD_PER_ARCMIN
    expected = math.sqrt(14.01381**2 + theta_s**2 / 12) if smearing else 14.01381
    assert abs(width / expected - 1) < 0.02
    assert abs(theta_s / step - 1) < 0.01


def test_pointing_error_is_constant_along_each_ring(tmp_path):
    paths = simulate_one(
        MODELS / "paper_pointing_error.toml",
        tmp_path,
        targets={"planets": ["jupiter"]},
        noise={"white_sigma_mk": 0.0},
    )
    ds = xr.load_dataset(paths[0])
    d1, d2 = ds.pointing_offset_d1_arcmin.values, ds.pointing_offset_d2_arcmin.values
    mag = np.hypot(d1, d2)
    assert mag.max() <= 1.0 and mag.max() > 0.9 and 0.35 < mag.mean() < 0.65  # U(0, 1')
    # the signal equals the beam at the nominal position shifted by the ring's offset
    from beaminfer.instrument.beams import GaussianBeam

    b = GaussianBeam(14.01381, 1.3, 0.0)
    idx = np.searchsorted(ds.ring_id.values, ds.ring.values)
    dd1 = d1[idx] * RAD_PER_ARCMIN
    dd2 = d2[idx] * RAD_PER_ARCMIN
    x = ds.x_t.values + ds.jac_x_d1.values * dd1 + ds.jac_x_d2.values * dd2
    y = ds.y_t.values + ds.jac_y_d1.values * dd1 + ds.jac_y_d2.values * dd2
    corr = (ds.distance_km.values / ds.attrs["mean_distance_km"]) ** 2
    j = ds.signal_mk.values * corr / ds.attrs["true_r_k_mk"]
    np.testing.assert_allclose(j, b.response(x, y), atol=1e-5)  # linearised offsets
    assert np.max(np.abs(j - b.response(ds.x_t.values, ds.y_t.values))) > 1e-2


def test_circle_mode_samples_every_circle(tmp_path):
    paths = simulate_one(
        MODELS / "paper_jupiter1_elliptical.toml",
        tmp_path,
        scanning={"sampling": "circle", "pointing_period_h": 0.1},
        mission={"duration_days": 120.0},
    )
    ds = xr.load_dataset(paths[0])
    assert ds.circle.max() == 5  # 6 circles per 6-minute ring
    assert np.all(np.diff(ds.time_s.values) >= 0)
