"""The window function of Gauss-Hermite beam posteriors, against independent computations."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from helpers import MODELS, healpy_window, simulate_one

from beaminfer.beams import shapelets
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.infer.physics import hermite_response
from beaminfer.products.window.compute import (
    gaussian_window,
    grid_window,
    shape_coordinates,
    sky_sigmas,
)
from beaminfer.products.window.hermite import (
    centroid_offsets,
    coefficient_matrix,
    coefficient_square,
    hermite_windows,
    whitened_beam,
    whitening_matrices,
)

#: A strongly non-Gaussian order-4 beam (coma a30, a03 and a square a22 term).
COEFFS4 = {
    "a30": 0.06,
    "a21": -0.02,
    "a12": 0.03,
    "a03": -0.05,
    "a40": -0.02,
    "a31": 0.01,
    "a22": 0.03,
    "a13": 0.0,
    "a04": 0.015,
}


def _response(sigma_arcmin, r, eps_deg, coeffs, order):
    """The model's own beam (infer.physics) as a function of direction-cosine offsets."""
    g1, g2 = shape_coordinates(r, eps_deg)
    sig = sigma_arcmin * RAD_PER_ARCMIN

    def response(u, v):
        return hermite_response(u, v, sig, float(g1), float(g2), coeffs, order, np)

    return response


def _grid_centroid(response, half_rad, step_rad):
    g = np.arange(-half_rad, half_rad + step_rad / 2, step_rad)
    u, v = np.meshgrid(g, g, indexing="ij")
    p = response(u, v)
    return float((p * u).sum() / p.sum()), float((p * v).sum() / p.sum())


# -- the beam, its centroid ------------------------------------------------------------------------
def test_batched_beam_is_the_models_response():
    rng = np.random.default_rng(4)
    order, n = 6, 5
    sig = rng.uniform(3e-3, 5e-3, n)
    g1, g2 = rng.normal(0, 0.3, (2, n))
    cf = {
        k: rng.normal(0, 3 * shapelets.prior_sd(k), n) for k in shapelets.coefficient_names(order)
    }
    u = rng.normal(0, 6e-3, (n, 2, 50))
    w = np.einsum("nij,njp->nip", whitening_matrices(sig, g1, g2), u)
    mine = whitened_beam(
        w[:, 0], w[:, 1], coefficient_square(coefficient_matrix(cf, order, n), order), order
    )
    ref = hermite_response(
        u[:, 0], u[:, 1], sig[:, None], g1[:, None], g2[:, None],
        {k: v[:, None] for k, v in cf.items()}, order, np,
    )  # fmt: skip
    np.testing.assert_allclose(mine, ref, rtol=1e-12, atol=1e-15)


def test_centroid_offset_against_plane_quadrature():
    """The closed-form centroid of the series = the first moment of the beam on a fine grid."""
    resp = _response(14.0, 1.3, 25.0, COEFFS4, 4)
    g1, g2 = shape_coordinates(1.3, 25.0)
    d = centroid_offsets(14.0, g1, g2, {k: np.array([v]) for k, v in COEFFS4.items()}, 4)[0]
    ref = _grid_centroid(resp, 160 * RAD_PER_ARCMIN, 0.25 * RAD_PER_ARCMIN)
    np.testing.assert_allclose(d, ref, rtol=1e-6, atol=1e-12)
    assert math.hypot(*d) > 0.5 * RAD_PER_ARCMIN  # the coma moves it by arcminutes


# -- the window against the Gaussian closed form and brute-force transforms ----------------------
@pytest.mark.parametrize("order", [4, 8])
def test_zero_coefficients_give_the_gaussian_closed_form(order):
    """All a_ij = 0: the transform equals the elliptical closed form (projected) to 1e-4."""
    rng = np.random.default_rng(order)
    n = 6
    sig = 14.0 + 0.2 * rng.standard_normal(n)
    r = 1.0 + np.abs(0.4 * rng.standard_normal(n))
    eps = rng.uniform(-90, 90, n)
    zero = {k: np.zeros(n) for k in shapelets.coefficient_names(order)}
    bl = hermite_windows(
        sig,
        *shape_coordinates(r, eps),
        zero,
        order,
        1500,
        x_star=DESIGN_X_STAR,
        y_star=DESIGN_Y_STAR,
    )
    sp, sm = sky_sigmas(sig, r, eps, DESIGN_X_STAR, DESIGN_Y_STAR)
    ref = gaussian_window(sp, sm, 1500)
    keep = ref >= 1e-3
    assert keep[:, 600].all()
    np.testing.assert_allclose(bl[keep], ref[keep], rtol=1e-4, atol=0)
    assert np.max(np.abs(bl - ref)) < 1e-9  # in fact the same small-angle window


def test_window_matches_healpy_transform_of_the_beam_map():
    """Nonzero coefficients: the Hankel transform about the centroid vs healpy's transform of the
    beam map with its (numerically found) centroid at the pole: to 3e-4 of B_0 (flat sky vs
    sphere, O(l^2 sigma^4)), while the Gaussian part alone, or the beam symmetrised about the
    Gaussian's centre instead of the centroid, miss by far more."""
    sigma, r, eps, lmax = 30.0, 1.3, 25.0, 500
    resp = _response(sigma, r, eps, COEFFS4, 4)
    centre = _grid_centroid(resp, 300 * RAD_PER_ARCMIN, 0.5 * RAD_PER_ARCMIN)
    ref = healpy_window(resp, centre, lmax, 256)
    g1, g2 = shape_coordinates(r, eps)
    cf = {k: np.array([v]) for k, v in COEFFS4.items()}
    bl = hermite_windows(sigma, g1, g2, cf, 4, lmax)[0]
    keep = ref**2 >= 1e-3
    assert keep.sum() > 250
    err = np.max(np.abs(bl[keep] - ref[keep]))
    assert err < 3e-4
    sp, sm = sky_sigmas(sigma, r, eps, 0.0, 0.0)
    gauss = gaussian_window(sp, sm, lmax)
    assert np.max(np.abs(gauss[keep] - ref[keep])) > 20 * err
    about_gaussian = hermite_windows(sigma, g1, g2, cf, 4, lmax, centre="gaussian")[0]
    assert np.max(np.abs(about_gaussian[keep] - ref[keep])) > 20 * err


def test_window_matches_ducc_transform_of_the_offaxis_beam():
    """At the paper's off-axis centre: the flat-sky transform on the projected sky plane vs
    ducc0's exact spherical transform of the direction-cosine beam about its centroid (found
    on a grid; the strong coefficients make the beam dip below zero, which a GridBeam refuses,
    so the response goes to the transform directly)."""
    from beaminfer.beams.harmonics import blm_from_offsets

    sigma, r, eps, lmax = 14.0, 1.35, 20.0, 1000
    resp = _response(sigma, r, eps, COEFFS4, 4)
    u0, v0 = _grid_centroid(resp, 150 * RAD_PER_ARCMIN, 0.25 * RAD_PER_ARCMIN)

    def about_centroid(du, dv):
        return resp(du + u0, dv + v0)

    blm = blm_from_offsets(
        about_centroid,
        lmax,
        0,
        x0=DESIGN_X_STAR + u0,
        y0=DESIGN_Y_STAR + v0,
        theta_max_rad=150 * RAD_PER_ARCMIN,
        nphi=256,
    )
    brute = blm.real * np.sqrt(4 * np.pi / (2 * np.arange(lmax + 1) + 1))
    g1, g2 = shape_coordinates(r, eps)
    cf = {k: np.array([v]) for k, v in COEFFS4.items()}
    bl = hermite_windows(sigma, g1, g2, cf, 4, lmax, x_star=DESIGN_X_STAR, y_star=DESIGN_Y_STAR)[0]
    keep = brute**2 >= 1e-3
    assert keep.sum() > 600
    np.testing.assert_allclose(bl[keep], brute[keep], rtol=5e-4, atol=0)
    # without the projection to the sky (x* = y* = 0) the window is off by the 1/z* area
    flat = hermite_windows(sigma, g1, g2, cf, 4, lmax)[0]
    assert np.max(np.abs(flat[keep] / brute[keep] - 1)) > 5e-3


# -- posteriors: reading, products, the sidelobe option, bad input --------------------------------
def _hermite_posterior(path, order=4, n=(2, 100), drop=(), model=None, seed=0, attrs=None):
    import arviz as az

    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(seed)
    post = {
        "sigma_arcmin": rng.normal(14.0, 0.01, n),
        "r": rng.normal(1.35, 0.002, n),
        "eps_deg": rng.normal(20.0, 0.2, n),
        "x_star": DESIGN_X_STAR + 0.05 * RAD_PER_ARCMIN * rng.standard_normal(n),
        "y_star": DESIGN_Y_STAR + 0.05 * RAD_PER_ARCMIN * rng.standard_normal(n),
    }
    for k in shapelets.coefficient_names(order):
        post[k] = rng.normal(COEFFS4.get(k, 0.0), 0.001, n)
    for k in drop:
        del post[k]
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(attrs or {})
    idata.posterior.attrs["model"] = model or f"hermite{order}"
    return write_posterior(idata, path)


def test_hermite_posterior_window_products_with_sidelobes(tmp_path):
    import json

    from beaminfer.products.window.compute import draw_windows
    from beaminfer.products.window.products import window_products
    from beaminfer.products.window.read import read_window_draws

    post = _hermite_posterior(tmp_path / "posterior_hermite4.nc")
    draws = read_window_draws([post])
    assert draws.order == 4 and sorted(draws.coeffs) == sorted(COEFFS4)
    bl_med = np.median(draws_windows := draw_windows(draws, 700), axis=0)
    assert draws_windows.shape == (200, 701)
    paths = window_products(
        [post], tmp_path / "w", lmax=700, sidelobe_fraction=0.02, sidelobe_rel_error=0.3
    )
    summary = json.loads((tmp_path / "w" / "window.json").read_text())
    assert summary["settings"]["model"] == "hermite4"
    assert "Gauss-Hermite" in summary["settings"]["method"]
    assert len(paths) == 5
    # the median window is that of the median beam, and f_sl scales it by ~(1 - 0.02)
    med = {k: np.array([v]) for k, v in COEFFS4.items()}
    g1, g2 = shape_coordinates(1.35, 20.0)
    one = hermite_windows(14.0, g1, g2, med, 4, 700, x_star=DESIGN_X_STAR, y_star=DESIGN_Y_STAR)
    assert np.max(np.abs(bl_med[:700] - one[0, :700])) < 5e-3
    from astropy.io import fits

    with fits.open(tmp_path / "w" / "window.fits") as hdul:
        with_sl = np.asarray(hdul["BANDS"].data["BL_MEDIAN"])
    assert with_sl[0] == 1.0
    np.testing.assert_allclose(with_sl[1:700] / bl_med[1:700], 0.98, atol=0.004)
    # the centroid is reported and lies off the Gaussian's centre (the coma terms)
    cx, cy = summary["settings"]["centroid_x_star"], summary["settings"]["centroid_y_star"]
    assert math.hypot(cx - DESIGN_X_STAR, cy - DESIGN_Y_STAR) > 0.5 * RAD_PER_ARCMIN


def test_incomplete_or_mislabelled_hermite_posterior_is_refused(tmp_path):
    from beaminfer.products.window.products import window_products

    bad = _hermite_posterior(tmp_path / "p1.nc", drop=("a40",))
    with pytest.raises(BeamInferError, match="a40"):
        window_products([bad], tmp_path / "w1", lmax=700)
    assert not (tmp_path / "w1").exists()
    odd = _hermite_posterior(tmp_path / "p2.nc", model="elliptical")
    with pytest.raises(BeamInferError, match="disagree"):
        window_products([odd], tmp_path / "w2", lmax=700)
    h4 = _hermite_posterior(tmp_path / "p3.nc")
    h6 = _hermite_posterior(tmp_path / "p4.nc", order=6)
    with pytest.raises(BeamInferError, match="different models"):
        window_products([h4, h6], tmp_path / "w3", lmax=700)
    assert not any((tmp_path / d).exists() for d in ("w2", "w3"))


# -- the physical-optics beam (a fast version of benchmarks/window_physical_optics.py) -----------
@pytest.fixture(scope="module")
def realistic_tod(sim_dir):
    path = sim_dir / "realistic_alpha80" / "jupiter_1.nc"
    if not path.exists():
        simulate_one(MODELS / "paper_realistic_alpha80.toml", path.parent)
    return path


def _laplace_windows(tod, kind, lmax, n_draws=1000):
    """Windows of draws from the MAP fit's Laplace approximation of the posterior."""
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model

    model = build_model([tod], kind)
    fit = fit_map(model, strict=False)
    theta = np.random.default_rng(1).multivariate_normal(fit["_vec"], fit["_cov"], n_draws)
    names = [n for n, _ in model.layout()]
    p = {k: theta[:, names.index(k)] for k in model.beam_names}
    sigma = np.exp(p["log_sigma"])
    x0 = model.x_star_nominal + np.mean(p["dx_arcmin"]) * RAD_PER_ARCMIN
    y0 = model.y_star_nominal + np.mean(p["dy_arcmin"]) * RAD_PER_ARCMIN
    if model.order:
        cf = {k: p[k] for k in shapelets.coefficient_names(model.order)}
        return hermite_windows(sigma, p["g1"], p["g2"], cf, model.order, lmax, x_star=x0, y_star=y0)
    r = np.exp(np.hypot(p["g1"], p["g2"]))
    eps = np.degrees(0.5 * np.arctan2(p["g2"], p["g1"]))
    return gaussian_window(*sky_sigmas(sigma, r, eps, x0, y0), lmax)


def test_grid_truth_found_through_the_sampled_tods_record(realistic_tod, tmp_path):
    """The embedded scenario names its grid file relative to a folder it has lost; the TOD's
    grid_source (sha256 checked) gives the input beam, whose window is the grid's (centroid)."""
    from beaminfer.config.scenario import load
    from beaminfer.formats.tod import read_tod
    from beaminfer.instrument.realistic import load_grid_beam
    from beaminfer.products.window.products import window_result

    tattrs = read_tod(realistic_tod).attrs
    # scenarios read from a file anchor their paths (config.paths): an embedded copy made
    # before that, or moved, names the grid relative to a folder it no longer has
    toml = re.sub(r'grid_file = "[^"]*/beams/', 'grid_file = "beams/', tattrs["scenario_toml"])
    assert 'grid_file = "beams/' in toml
    attrs = {"scenario_toml": toml, "files": [str(realistic_tod)]}
    post = _hermite_posterior(tmp_path / "posterior_hermite4.nc", attrs=attrs)
    res = window_result([post], lmax=700)
    assert res.truth_check["available"], res.notes
    assert "sha256 checked" in res.truth_check["source"]
    beam = load_grid_beam(load(MODELS / "paper_realistic_alpha80.toml"))
    np.testing.assert_allclose(res.truth, grid_window(beam, 700), rtol=0, atol=1e-12)


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_physical_optics_bands_cover_the_grid_window_with_hermite8(realistic_tod):
    """The 30 GHz physical-optics beam: the hermite8 95 % band (Laplace draws about the MAP)
    covers the grid's own B_l^2 (about its centroid) at every l <= 600; the elliptical
    Gaussian's misses most multipoles (by ~20 % at l = 600)."""
    from beaminfer.config.scenario import load
    from beaminfer.instrument.realistic import load_grid_beam

    lmax = 700
    truth = grid_window(load_grid_beam(load(MODELS / "paper_realistic_alpha80.toml")), lmax) ** 2
    out = {}
    for kind in ("hermite8", "elliptical"):
        q = np.quantile(_laplace_windows(realistic_tod, kind, lmax) ** 2, [0.025, 0.975], axis=0)
        miss = (truth < q[0]) | (truth > q[1])
        out[kind] = np.nonzero(miss[: 600 + 1])[0]
    assert out["hermite8"].size == 0, out["hermite8"]
    assert out["elliptical"].size > 300


def test_bessel_orders_are_scipys_jv():
    """J_0 ... J_24 by recurrence (upward for x > 24, Miller's below) equal scipy's jv."""
    from scipy.special import jv

    from beaminfer.products.window.hermite import bessel_orders

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(0, 30, 3000), rng.uniform(0, 300, 3000), [0, 1e-9, 24, 25]])
    got = bessel_orders(24, x)
    want = np.array([jv(m, x) for m in range(25)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    assert bessel_orders(0, np.array([0.0, 2.0])).shape == (1, 2)
