"""The hermite<n> beam models: Gauss-Hermite basis, nesting of Eq. 1, MAP and NUTS fits."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import map_fit, shared_transit
from numpy.polynomial import hermite as nph

from beaminfer.beams import registry, shapelets
from beaminfer.infer.params import BEAM_NAMES
from beaminfer.infer.physics import beam_response, hermite_response


@pytest.mark.parametrize(("r", "eps_deg"), [(1.0, 0.0), (1.3, 0.0), (1.3, 37.0), (2.5, -80.0)])
def test_the_two_forms_of_eq1_are_one_function(r, eps_deg):
    """The simulator's principal-axis form and the inference's shape-coordinate form
    (numpy and JAX) of beams/gaussian.py agree to rounding, r = 1 included."""
    from beaminfer.beams import gaussian

    sigma = 14.0 * math.pi / 180 / 60
    sp, sm = sigma * math.sqrt(r), sigma / math.sqrt(r)
    rng = np.random.default_rng(3)
    u1, u2 = rng.normal(0.0, 2 * sigma, (2, 200))
    axes = gaussian.axes_response(u1, u2, sp, sm, math.radians(eps_deg), np)
    s, g1, g2 = gaussian.shape_of_axes(sp, sm, math.radians(eps_deg))
    assert s == pytest.approx(sigma, rel=1e-14)
    np.testing.assert_allclose(gaussian.response(u1, u2, s, g1, g2, np), axes, rtol=1e-12)
    jx = gaussian.response(jnp.asarray(u1), jnp.asarray(u2), s, g1, g2, jnp)
    np.testing.assert_allclose(np.asarray(jx), axes, rtol=1e-6)
    assert axes.min() < 0.1 < 0.9 < axes.max()  # the draws reach into the wings


def test_normalised_hermite_polynomials_match_numpy():
    x = np.linspace(-5, 5, 41)
    h = shapelets.hermite_values(x, 8)
    for k in range(9):
        coef = np.zeros(k + 1)
        coef[k] = 1.0
        ref = nph.hermval(x, coef) / math.sqrt(2.0**k * math.factorial(k))
        np.testing.assert_allclose(h[k], ref, rtol=1e-12, atol=1e-12)


def test_basis_is_orthonormal_in_the_plane():
    # int h_i(x) h_j(x) exp(-x^2) dx = sqrt(pi) delta_ij, by Gauss-Hermite quadrature
    x, w = nph.hermgauss(40)
    h = np.array(shapelets.hermite_values(x, 8))
    gram = (h * w) @ h.T / math.sqrt(math.pi)
    np.testing.assert_allclose(gram, np.eye(9), atol=1e-12)


def test_plane_integral_factor_against_quadrature():
    rng = np.random.default_rng(3)
    order = 6
    coeffs = {n: rng.normal(0, 0.1) for n in shapelets.coefficient_names(order)}
    g = np.linspace(-12, 12, 1201)
    w1, w2 = np.meshgrid(g, g)
    beam = np.exp(-0.5 * (w1**2 + w2**2)) * shapelets.series(w1, w2, coeffs, order)
    integral = beam.sum() * (g[1] - g[0]) ** 2 / (2 * math.pi)
    assert shapelets.plane_integral_factor(coeffs, order) == pytest.approx(integral, rel=1e-10)
    assert shapelets.plane_integral_factor(coeffs, order) != pytest.approx(1.0, abs=1e-3)


def test_modes_leave_out_the_gaussians_own_orders_and_priors_shrink():
    assert shapelets.modes(3) == [(3, 0), (2, 1), (1, 2), (0, 3)]
    assert len(shapelets.coefficient_names(4)) == 9
    assert BEAM_NAMES["hermite4"][:5] == BEAM_NAMES["elliptical"]
    taus = [shapelets.prior_sd(f"a{k}0") for k in range(3, 9)]
    assert all(b < a for a, b in zip(taus, taus[1:], strict=False))
    assert registry.order_of("hermite6") == 6 and registry.order_of("elliptical") == 0


def test_whitened_coordinates_give_the_gaussians_exponent():
    rng = np.random.default_rng(1)
    u1, u2 = rng.normal(0, 5e-3, (2, 50))
    sigma, g1, g2 = 4e-3, 0.2, -0.15
    zero = {n: 0.0 for n in shapelets.coefficient_names(5)}
    np.testing.assert_allclose(
        hermite_response(u1, u2, sigma, g1, g2, zero, 5, np),
        beam_response(u1, u2, sigma, g1, g2, np),
        rtol=1e-13,
    )
    # the whitened frame is the principal-axis frame rotated by eps: w1^2 + w2^2 = q/sigma^2,
    # and an order-3 mode along the major axis (eps = 0, r > 1: x) is odd in x only
    a = dict(zero, a30=0.05)
    j_plus = hermite_response(u1, 0 * u2, sigma, 0.3, 0.0, a, 5, np)
    j_minus = hermite_response(-u1, 0 * u2, sigma, 0.3, 0.0, a, 5, np)
    g = beam_response(u1, 0 * u2, sigma, 0.3, 0.0, np)
    np.testing.assert_allclose(j_plus + j_minus, 2 * g, rtol=1e-12)
    assert np.max(np.abs(j_plus - g)) > 1e-3


def test_hermite_model_at_zero_coefficients_is_the_elliptical_model(tods):
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.models import BeamModel

    transits = load_transits([tods[("elliptical", "jupiter", 1)]])
    ell = BeamModel("elliptical", transits)
    her = BeamModel("hermite4", transits)
    v = np.asarray(ell.initial_vector())
    pe = ell.unpack(v)
    ph = {**pe, **{n: 0.0 for n in shapelets.coefficient_names(4)}}
    np.testing.assert_allclose(
        np.asarray(her.model_signal(her.pack(ph))[0]),
        np.asarray(ell.model_signal(jnp.asarray(v))[0]),
        rtol=1e-12,
        atol=1e-15,
    )
    _, sd = her.prior_vectors()
    assert sd[-1] == pytest.approx(her.priors.r_k_log_sd)
    names = [n for n, _ in her.layout()]
    assert sd[names.index("a40")] == pytest.approx(shapelets.TAU_3 * shapelets.TAU_RATIO)


def _coefficient_z(model, fit):
    names = [n for n, _ in model.layout()]
    err = np.sqrt(np.diag(fit["_cov"]))
    return {n: fit["_vec"][i] / err[i] for i, n in enumerate(names) if n.startswith("a")}


def test_gaussian_input_hermite_coefficients_consistent_with_zero(sim_dir):
    gaussian_tod = shared_transit(sim_dir, "gaussian")
    model, fit = map_fit(gaussian_tod, "hermite4")
    z = _coefficient_z(model, fit)
    assert len(z) == 9
    assert max(abs(v) for v in z.values()) < 3.0
    _, ell = map_fit(gaussian_tod, "elliptical")
    # the Gaussian part is the same beam: sigma and r within 0.2 of their errors
    for name in ("sigma_arcmin", "r"):
        a, b = fit["params"][name], ell["params"][name]
        assert abs(a["value"] - b["value"]) < 0.2 * b["error"]


def test_physical_optics_beam_needs_the_hermite_terms(sim_dir):
    realistic_tod = shared_transit(sim_dir, "realistic")
    model, fit = map_fit(realistic_tod, "hermite4")
    _, ell = map_fit(realistic_tod, "elliptical")
    assert ell["chi2_dof"] > 1.3
    assert abs(fit["chi2_dof"] - 1.0) < 0.01
    assert max(abs(v) for v in _coefficient_z(model, fit).values()) > 10.0
