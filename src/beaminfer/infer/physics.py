"""The transit signal model in JAX: Eq. 1 in (sigma, g1, g2) coordinates, and Eq. 2 scaled by r_k.

The beam responses are the families' own (:mod:`beaminfer.beams.gaussian` for Eq. 1,
:mod:`beaminfer.beams.shapelets` and :mod:`beaminfer.beams.wings` for the Gauss-Hermite
series and its wings), evaluated here with ``xp = jax.numpy``.
"""

from __future__ import annotations

import re

import jax.numpy as jnp

from beaminfer.beams import gaussian, shapelets, wings
from beaminfer.constants import RAD_PER_ARCMIN


def beam_response(u1, u2, sigma_rad, g1, g2, xp=jnp):
    """J(u) for offsets u = (x - x*, y - y*): Eq. 1, :func:`beaminfer.beams.gaussian.response`."""
    return gaussian.response(u1, u2, sigma_rad, g1, g2, xp)


def hermite_order(nat) -> int:
    """The Gauss-Hermite order of a parameter dict: the largest i + j of its ``a<i><j>``."""
    orders = [sum(shapelets.mode_of(k)) for k in nat if re.fullmatch(r"a\d\d", k)]
    return max(orders, default=0)


def hermite_response(u1, u2, sigma_rad, g1, g2, coeffs, order, xp=jnp):
    """J(u) of the ``hermite<order>`` beam: the Gaussian times its Gauss-Hermite series.

    See :mod:`beaminfer.beams.shapelets`; ``coeffs`` maps ``a<i><j>`` to coefficients.
    Where it also holds ``wing<k>`` (the ``hermite<n>w`` models), the radial wing
    profile of :mod:`beaminfer.beams.wings` is added:
    ``J = exp(-|w|^2/2) (1 + S(w)) + sum c_k g_k(|w|)``.
    """
    w1, w2 = shapelets.whitened(u1, u2, sigma_rad, g1, g2, gaussian.cosh_sinhc, xp)
    j = xp.exp(-0.5 * (w1**2 + w2**2)) * shapelets.series(w1, w2, coeffs, order)
    if wings.names_in(coeffs):
        j = j + wings.profile(w1, w2, coeffs, xp)
    return j


def transit_model(
    nat, data, x_star_nominal, y_star_nominal, log_r_k, offsets_rad=None, smear_nodes=None, xp=jnp
):
    """Model signal (mK) at the samples of one transit.

    ``data`` holds arrays x_t, y_t, dist_corr, ring, jac (4, n), smear (2, n);
    ``offsets_rad`` (n_rings, 2) spin-axis offsets of the pointing model;
    ``smear_nodes`` fractions of a sample over which to average (rotation smearing);
    ``xp`` the array module (jax.numpy for the models, numpy for quick evaluations).
    ``nat`` with coefficients ``a<i><j>`` (the ``hermite<n>`` models) multiplies the
    Gaussian by its Gauss-Hermite series (:mod:`beaminfer.beams.shapelets`); with
    ``wing<k>`` too (``hermite<n>w``) the radial wing profile is added.
    """
    x = data["x_t"]
    y = data["y_t"]
    if offsets_rad is not None:
        d1 = offsets_rad[data["ring"], 0]
        d2 = offsets_rad[data["ring"], 1]
        jac = data["jac"]
        x = x + jac[0] * d1 + jac[1] * d2
        y = y + jac[2] * d1 + jac[3] * d2
    u1 = x - (x_star_nominal + nat["dx_arcmin"] * RAD_PER_ARCMIN)
    u2 = y - (y_star_nominal + nat["dy_arcmin"] * RAD_PER_ARCMIN)
    sigma = xp.exp(nat["log_sigma"]) * RAD_PER_ARCMIN
    g1 = nat.get("g1", 0.0)
    g2 = nat.get("g2", 0.0)
    order = hermite_order(nat)
    if order:

        def response(a1, a2, sigma, g1, g2, xp):
            return hermite_response(a1, a2, sigma, g1, g2, nat, order, xp)

    else:
        response = beam_response
    if smear_nodes is None:
        j = response(u1, u2, sigma, g1, g2, xp)
    else:
        j = 0.0
        for f in smear_nodes:
            j = j + response(
                u1 + f * data["smear"][0], u2 + f * data["smear"][1], sigma, g1, g2, xp
            )
        j = j / len(smear_nodes)
    return xp.exp(log_r_k) * data["dist_corr"] * j
