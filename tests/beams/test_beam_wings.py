"""The hermite<n>w beams (Gauss-Hermite core plus a radial wing profile), against independent
computations: plane and sphere integrals by brute-force quadrature, the window by healpy's
transform of the beam map, the zero-wing limit, and a MAP fit of a simulated ring."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import healpy_window, shared_transit

from beaminfer.beams import shapelets, wings
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN
from beaminfer.infer.physics import hermite_response
from beaminfer.products.window.compute import shape_coordinates
from beaminfer.products.window.hermite import centroid_offsets, hermite_windows

#: An order-4 beam with coma and a wing shoulder of a few 1e-3 of the peak (ring at |w| ~ 3-4).
COEFFS4 = {"a30": 0.05, "a21": -0.02, "a12": 0.03, "a03": -0.04, "a40": -0.02}
COEFFS4 |= {"a31": 0.01, "a22": 0.03, "a13": 0.0, "a04": 0.015}
WINGS = {"wing0": 1.5, "wing1": -0.8, "wing2": 2.0, "wing3": 1.0, "wing4": -1.2}


def _response(sigma_arcmin, r, eps_deg, coeffs, order=4):
    g1, g2 = shape_coordinates(r, eps_deg)
    sig = sigma_arcmin * RAD_PER_ARCMIN

    def response(u, v):
        return hermite_response(u, v, sig, float(g1), float(g2), coeffs, order, np)

    return response


def _spline(x, t, h):
    """The cubic B-spline on knots t, t + h, ..., t + 4h by the Cox-de Boor recursion."""
    knots = t + h * np.arange(5)
    b = [((x >= knots[i]) & (x < knots[i + 1])).astype(float) for i in range(4)]
    for p in range(1, 4):
        b = [
            (x - knots[i]) / (p * h) * b[i] + (knots[i + p + 1] - x) / (p * h) * b[i + 1]
            for i in range(4 - p)
        ]
    return b[0]


def test_wing_basis_is_the_cubic_b_spline_and_its_radial_integral_is_exact():
    """g_k = the Cox-de Boor cubic B-spline; I_k = int g_k rho d rho by 1-D quadrature."""
    rho = np.linspace(0.0, 9.0, 9001)
    for g, t, i_k in zip(
        wings.basis(rho, np), wings.knots(), wings.radial_integrals(), strict=True
    ):
        np.testing.assert_allclose(g, _spline(rho, t, wings.H), atol=1e-12)
        assert g[rho <= wings.W_IN].max() == 0.0 and g[rho >= wings.W_OUT].max() == 0.0
        np.testing.assert_allclose(np.trapezoid(g * rho, rho), i_k, rtol=1e-6)


def test_wing_plane_and_sphere_integrals_against_2d_quadrature():
    """Omega_plane and Omega_sphere of a hermite4w beam (coma, a ring, off axis at the paper's
    centre) = a brute-force sum of the model's response (/ z) over a fine direction-cosine grid."""
    sigma, r, eps = 14.0, 1.3, 25.0
    coeffs = COEFFS4 | WINGS
    resp = _response(sigma, r, eps, coeffs)
    step, half = 0.2 * RAD_PER_ARCMIN, 12 * 1.3 * sigma * RAD_PER_ARCMIN
    g = np.arange(-half, half + step / 2, step)
    u, v = np.meshgrid(g, g, indexing="ij")
    j = resp(u, v)
    z = np.sqrt(1.0 - (DESIGN_X_STAR + u) ** 2 - (DESIGN_Y_STAR + v) ** 2)
    plane_ref, sphere_ref = j.sum() * step**2, (j / z).sum() * step**2
    g1, g2 = shape_coordinates(r, eps)
    sig = sigma * RAD_PER_ARCMIN
    sphere, plane = shapelets.sphere_solid_angle_sr(
        sig, g1, g2, DESIGN_X_STAR, DESIGN_Y_STAR, coeffs, 4
    )
    np.testing.assert_allclose(plane, plane_ref, rtol=2e-6)
    np.testing.assert_allclose(sphere, sphere_ref, rtol=2e-6)
    factor = shapelets.plane_integral_factor(coeffs, 4)
    np.testing.assert_allclose(2 * math.pi * sig**2 * factor, plane_ref, rtol=2e-6)
    # the wings' own share is resolved: without them the integral differs by far more
    no_wings = 2 * math.pi * sig**2 * shapelets.plane_integral_factor(COEFFS4, 4)
    assert abs(no_wings / plane_ref - 1) > 1e-3


def test_zero_wings_are_the_hermite_model_exactly(sim_dir):
    """All wing amplitudes 0: the response, the transit model, the window and the centroid are
    those of hermite<n>, bit for bit; the model's prior and layout only add the wing names."""
    from beaminfer.infer.products import build_model

    resp4 = _response(14.0, 1.3, 25.0, COEFFS4)
    zero = {k: 0.0 for k in wings.NAMES}
    resp4w = _response(14.0, 1.3, 25.0, COEFFS4 | zero)
    g = np.linspace(-100, 100, 81) * RAD_PER_ARCMIN
    u, v = np.meshgrid(g, g)
    assert np.array_equal(resp4(u, v), resp4w(u, v))
    rng = np.random.default_rng(3)
    n = 5
    sig, r, eps = 14 + rng.standard_normal(n), 1.2 + 0.1 * rng.random(n), rng.uniform(-90, 90, n)
    cf = {k: v * (1 + 0.3 * rng.standard_normal(n)) for k, v in COEFFS4.items()}
    cfw = cf | {k: np.zeros(n) for k in wings.NAMES}
    g1, g2 = shape_coordinates(r, eps)
    kw = {"x_star": DESIGN_X_STAR, "y_star": DESIGN_Y_STAR}
    a = hermite_windows(sig, g1, g2, cf, 4, 700, **kw)
    b = hermite_windows(sig, g1, g2, cfw, 4, 700, **kw)
    assert np.array_equal(a, b)
    assert np.array_equal(
        centroid_offsets(sig, g1, g2, cf, 4), centroid_offsets(sig, g1, g2, cfw, 4)
    )
    tod = shared_transit(sim_dir, "gaussian")
    m4, m4w = build_model([str(tod)], "hermite4"), build_model([str(tod)], "hermite4w")
    assert m4w.beam_names == m4.beam_names + wings.NAMES
    assert all(m4w.prior.sd[k] == 1.0 and m4w.prior.mean[k] == 0.0 for k in wings.NAMES)
    p = m4.unpack(m4.initial_vector()) | {k: 0.0 for k in COEFFS4} | COEFFS4
    s4 = m4.model_signal(m4.pack(p))[0]
    s4w = m4w.model_signal(m4w.pack(p | zero))[0]
    assert np.array_equal(np.asarray(s4), np.asarray(s4w))


def test_wing_window_matches_healpy_transform_of_the_beam_map():
    """A hermite4w beam's window (about its closed-form centroid) vs healpy map2alm of the beam
    map with its numerically found centroid at the pole, to 3e-4 of B_0; the same beam without
    its wings misses by more than 10 times that."""
    sigma, r, eps, lmax = 30.0, 1.3, 25.0, 500
    coeffs = COEFFS4 | WINGS
    resp = _response(sigma, r, eps, coeffs)
    step, half = 0.5 * RAD_PER_ARCMIN, 300 * RAD_PER_ARCMIN
    g = np.arange(-half, half + step / 2, step)
    u, v = np.meshgrid(g, g, indexing="ij")
    p = resp(u, v)
    centre = float((p * u).sum() / p.sum()), float((p * v).sum() / p.sum())
    g1, g2 = shape_coordinates(r, eps)
    cf = {k: np.array([val]) for k, val in coeffs.items()}
    np.testing.assert_allclose(
        centroid_offsets(sigma, g1, g2, cf, 4)[0], centre, rtol=1e-6, atol=1e-12
    )
    ref = healpy_window(resp, centre, lmax, 256)
    bl = hermite_windows(sigma, g1, g2, cf, 4, lmax)[0]
    keep = ref**2 >= 1e-3
    assert keep.sum() > 150
    err = np.max(np.abs(bl[keep] - ref[keep]))
    assert err < 3e-4
    no_wings = hermite_windows(sigma, g1, g2, {k: cf[k] for k in COEFFS4}, 4, lmax)[0]
    assert np.max(np.abs(no_wings[keep] - ref[keep])) > 10 * err


@pytest.fixture(scope="module")
def ring_transit(sim_dir):
    """Paper Jupiter I's transit with its signal replaced by a hermite4w beam's (a ring) + noise."""
    from beaminfer.infer.fit import truth_vector
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.products import build_model

    model = build_model([str(shared_transit(sim_dir, "gaussian"))], "hermite4w")
    p = model.unpack(truth_vector(model)) | WINGS
    t = model.transits[0]
    clean = np.asarray(model.model_signal(model.pack(p))[0])
    noise = np.random.default_rng(11).standard_normal(t.n) * t.sigma_mk
    ringed = dataclasses.replace(t, obs_mk=clean + noise)

    def fit(kind):
        from beaminfer.infer.fit import fit_map

        m = BeamModel(kind, [ringed], priors=model.priors, noise="white")
        return m, fit_map(m, strict=False)

    return p, fit


def test_map_fit_recovers_a_simulated_ring(ring_transit):
    """hermite4w's MAP fit of a transit through a beam with a ring recovers the wing amplitudes
    (each within 4 of its error) and the wing power; hermite4 cannot fit it (chi2 far worse)."""
    truth, fit = ring_transit
    m4w, f4w = fit("hermite4w")
    m4, f4 = fit("hermite4")
    got = m4w.unpack(np.asarray(f4w["_vec"]))
    sd = m4w.unpack(np.sqrt(np.diag(np.asarray(f4w["_cov"]))))
    pulls = {k: (float(got[k]) - truth[k]) / float(sd[k]) for k in wings.NAMES}
    assert all(abs(x) < 4 for x in pulls.values()), pulls
    # the wing power sum c_k I_k (linear in the amplitudes; ~1 % of the beam): measured to
    # < 30 % (it trades off against sigma and the even modes), recovered
    idx = [i for i, (name, _) in enumerate(m4w.layout()) if name in wings.NAMES]
    grad = np.array(wings.prior_scales()) * np.array(wings.radial_integrals())
    mass_sd = math.sqrt(grad @ np.asarray(f4w["_cov"])[np.ix_(idx, idx)] @ grad)
    mass_true = wings.plane_mass(truth)
    mass = wings.plane_mass({k: float(got[k]) for k in wings.NAMES})
    assert mass_sd < 0.3 * mass_true
    assert abs(mass - mass_true) < 3 * mass_sd
    # without wings the ring is not fitted: chi2 worse by far more than 5 parameters' worth
    assert (f4["chi2_dof"] * f4["dof"] - f4w["chi2_dof"] * f4w["dof"]) > 30


def test_wing_posterior_reaches_the_window_budget_and_selection(ring_transit):
    """A hermite4w posterior (Laplace draws of the ring fit): its draws carry the wings into the
    window (= hermite_windows of the draws' own parameters), the budget's solid angles, and the
    check of mislabelled posteriors; the selection's wing family is elliptical, hermite3w, ..."""
    import arviz as az

    from beaminfer.errors import BeamInferError
    from beaminfer.formats.posterior import PosteriorError
    from beaminfer.products.budget.draws import hermite_factors
    from beaminfer.products.window.compute import draw_windows
    from beaminfer.products.window.read import posterior_draws
    from beaminfer.workflow.select import candidates, laplace_posterior

    _, fit = ring_transit
    model, f = fit("hermite4w")
    idata = laplace_posterior(model, f, chains=1, draws=40, seed=2)
    draws = posterior_draws(idata)
    assert draws.order == 4 and set(wings.NAMES) <= set(draws.coeffs)
    g1, g2 = shape_coordinates(draws.r, draws.eps_deg)
    x0, y0 = float(np.mean(draws.x_star)), float(np.mean(draws.y_star))
    ref = hermite_windows(draws.sigma_arcmin, g1, g2, draws.coeffs, 4, 400, x_star=x0, y_star=y0)
    assert np.array_equal(draw_windows(draws, 400), ref)
    flat = {k: np.asarray(v) for k, v in draws.coeffs.items()}
    flat |= {"sigma_arcmin": draws.sigma_arcmin, "g1": g1, "g2": g2}
    flat |= {"x_star": draws.x_star, "y_star": draws.y_star}
    sphere_fac, plane_fac = hermite_factors(flat, 4)
    sig = draws.sigma_arcmin * RAD_PER_ARCMIN
    sphere, plane = shapelets.sphere_solid_angle_sr(
        sig, g1, g2, draws.x_star, draws.y_star, draws.coeffs, 4
    )
    np.testing.assert_allclose(plane_fac, plane / (2 * math.pi * sig**2), rtol=1e-12)
    without = {k: v for k, v in draws.coeffs.items() if k not in wings.NAMES}
    _, plane0 = shapelets.sphere_solid_angle_sr(sig, g1, g2, draws.x_star, draws.y_star, without, 4)
    assert np.all(np.abs(plane / plane0 - 1) > 1e-3)  # the ring's power is in the solid angle
    post = idata.posterior
    for bad in (post.assign_attrs(model="hermite4"), post.drop_vars("wing3")):
        with pytest.raises(PosteriorError, match="wing"):
            posterior_draws(az.InferenceData(posterior=bad))
    assert candidates(4, "wings") == ["elliptical", "hermite3w", "hermite4w"]
    with pytest.raises(BeamInferError, match="family"):
        candidates(4, "splines")
