"""The elliptical Gaussian beam of Eq. 1, written once against an array namespace.

With eta = ln r, r = sigma_+ / sigma_- >= 1, sigma = sqrt(sigma_+ sigma_-) and the shape
coordinates g1 = eta cos 2e, g2 = eta sin 2e (e the angle of the major axis from x_T
towards y_T), G = [[g1, g2], [g2, -g1]] has G^2 = eta^2 I and the beam's precision
matrix is

    sigma^-2 expm(-G) = sigma^-2 (cosh(eta) I - sinh(eta)/eta G),

an entire function of (g1, g2): no pole or wall at r = 1. The response at offsets
u = (x - x*, y - y*) from the centre is

    J(u) = exp(-q / (2 sigma^2)),  q = cosh(eta) |u|^2 - sinh(eta)/eta (g1 (u1^2 - u2^2)
                                        + 2 g2 u1 u2),

equal to exp(-1/2 ((R u)_1^2 / sigma_+^2 + (R u)_2^2 / sigma_-^2)) with R the rotation by
e (the paper's form, :func:`axes_response`). Both forms live here and nowhere else;
``xp`` is :mod:`numpy` (the simulator's :class:`~beaminfer.instrument.beams.GaussianBeam`
and the grid beams' fits evaluate :func:`axes_response`, bit for bit the arithmetic the
TODs were always drawn with) or :mod:`jax.numpy` (the NumPyro models evaluate
:func:`response`, :mod:`beaminfer.infer.physics`). This module
imports nothing but the array namespace it is handed, so that the instrument layer
below ``beams/`` may use it (the one arrow up the layers, named in pyproject.toml).
"""

from __future__ import annotations

import math

#: The family's natural parameters (:mod:`beaminfer.infer.params`): centroid offsets
#: from the nominal centre (arcmin), ln sigma (arcmin) and the shape coordinates.
PARAMETER_NAMES = ("dx_arcmin", "dy_arcmin", "log_sigma", "g1", "g2")
#: The circular case's (r = 1: g1 = g2 = 0).
CIRCULAR_PARAMETER_NAMES = PARAMETER_NAMES[:3]


def cosh_sinhc(eta2, xp):
    """cosh(eta) and sinh(eta)/eta from eta^2, smooth (and differentiable) at 0.

    Parameters
    ----------
    eta2 : array_like
        eta^2 >= 0.
    xp : module
        The array namespace (numpy or jax.numpy).

    Returns
    -------
    tuple
        (cosh eta, sinh(eta) / eta).
    """
    small = eta2 < 1e-8
    safe = xp.where(small, 1.0, eta2)
    eta = xp.sqrt(safe)
    cosh = xp.where(small, 1.0 + eta2 / 2.0, xp.cosh(eta))
    sinhc = xp.where(small, 1.0 + eta2 / 6.0, xp.sinh(eta) / eta)
    return cosh, sinhc


def response(u1, u2, sigma_rad, g1, g2, xp):
    """J(u) of Eq. 1 at offsets u = (x - x*, y - y*) from the beam centre, peak 1.

    Parameters
    ----------
    u1, u2 : array_like
        Offsets in direction cosines (rad).
    sigma_rad : float or array_like
        sigma = sqrt(sigma_+ sigma_-).
    g1, g2 : float or array_like
        The shape coordinates (ln r cos 2e, ln r sin 2e).
    xp : module
        The array namespace (numpy or jax.numpy).

    Returns
    -------
    array
        J, the broadcast shape of the inputs.
    """
    cosh, sinhc = cosh_sinhc(g1**2 + g2**2, xp)
    q = cosh * (u1**2 + u2**2) - sinhc * (g1 * (u1**2 - u2**2) + 2.0 * g2 * u1 * u2)
    return xp.exp(-0.5 * q / sigma_rad**2)


def axes_response(u1, u2, sigma_plus_rad, sigma_minus_rad, eps_rad, xp):
    """J(u) of Eq. 1 in the paper's principal-axis form, peak 1.

    ``exp(-1/2 ((R u)_1^2 / sigma_+^2 + (R u)_2^2 / sigma_-^2))``, R the rotation by e: the
    same function as :func:`response` of :func:`shape_of_axes`' coordinates (equal to
    rounding), in the arithmetic the simulator's TODs have always been drawn with.

    Parameters
    ----------
    u1, u2 : array_like
        Offsets from the beam centre in direction cosines (rad).
    sigma_plus_rad, sigma_minus_rad : float
        Dispersions along the major and the minor axis.
    eps_rad : float
        Angle of the major axis from x_T towards y_T.
    xp : module
        The array namespace (numpy or jax.numpy).

    Returns
    -------
    array
        J, the broadcast shape of the inputs.
    """
    c, s = xp.cos(eps_rad), xp.sin(eps_rad)
    a = c * u1 + s * u2
    b = -s * u1 + c * u2
    return xp.exp(-0.5 * ((a / sigma_plus_rad) ** 2 + (b / sigma_minus_rad) ** 2))


def shape_of_axes(sigma_plus_rad: float, sigma_minus_rad: float, eps_rad: float):
    """(sigma, g1, g2) of the principal-axis form (sigma_+, sigma_-, e).

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad : float
        Dispersions along the major and the minor axis.
    eps_rad : float
        Angle of the major axis from x_T towards y_T.

    Returns
    -------
    tuple of float
        sigma = sqrt(sigma_+ sigma_-), g1 = ln r cos 2e, g2 = ln r sin 2e.
    """
    eta = math.log(sigma_plus_rad / sigma_minus_rad)
    sigma = math.sqrt(sigma_plus_rad * sigma_minus_rad)
    return sigma, eta * math.cos(2.0 * eps_rad), eta * math.sin(2.0 * eps_rad)
