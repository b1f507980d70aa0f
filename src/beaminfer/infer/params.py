"""The fitted parameters: natural (sampler) coordinates and the paper's reported ones.

Natural coordinates, all O(1) and unconstrained:
``dx_arcmin``, ``dy_arcmin`` (centroid offsets from the nominal x*, y*),
``log_sigma`` (ln of sigma in arcmin), ``g1``, ``g2`` (ln r times cos 2 eps,
sin 2 eps: no wall at r = 1 and epsilon's 180 deg period built in), and
``log_r_k`` (ln of r_k in mK, one per transit); the ``hermite<n>`` models add the
Gauss-Hermite coefficients ``a<i><j>`` (:mod:`beaminfer.beams.shapelets`), the
``hermite<n>w`` models also the standardised wing amplitudes ``wing<k>``
(:mod:`beaminfer.beams.wings`).
Reported (paper convention): sigma_arcmin, r = exp(sqrt(g1^2 + g2^2)) >= 1,
eps_deg = 1/2 atan2(g2, g1) in (-90, 90], x_star, y_star, r_k_mk.

:func:`reported` and :func:`natural` are the one conversion each way; every
module that converts (the models, the MAP fit, the validation ensembles) calls them.

epsilon is an axis angle (period 180 deg): draws of it are summarised with
:func:`~beaminfer.beams.axes.axis_mean_deg` and :func:`~beaminfer.beams.axes.axis_centred`,
not by linear moments of the wrapped values (which fail for a posterior straddling +-90 deg).
"""

from __future__ import annotations

import math

from beaminfer.beams import registry, shapelets
from beaminfer.constants import RAD_PER_ARCMIN

#: The Gaussian part's natural parameters of the elliptical beam.
GAUSSIAN_NAMES = ("dx_arcmin", "dy_arcmin", "log_sigma", "g1", "g2")
#: model kind -> its natural beam parameters (``hermite<n>``: the elliptical Gaussian's
#: and the Gauss-Hermite coefficients ``a<i><j>``, 3 <= i + j <= n; ``hermite<n>w``: those
#: and the wing amplitudes ``wing<k>``).
BEAM_NAMES = {
    "elliptical": GAUSSIAN_NAMES,
    "circular": ("dx_arcmin", "dy_arcmin", "log_sigma"),
    **{
        kind: GAUSSIAN_NAMES + shapelets.shape_names(kind)
        for kind in registry.HERMITE_KINDS + registry.WING_KINDS
    },
}
REPORTED = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk")


def _eta(g1, g2, xp):
    """ln r = |(g1, g2)|: :func:`math.hypot` for floats, else differentiable at 0."""
    if xp is math:
        return math.hypot(g1, g2)
    return xp.sqrt(g1**2 + g2**2 + 1e-300)


def reported(nat: dict, x_star_nominal: float, y_star_nominal: float, xp) -> dict:
    """Reported parameters of natural ones.

    Parameters
    ----------
    nat : dict
        Natural parameters: ``dx_arcmin``, ``dy_arcmin``, ``log_sigma``, optionally
        ``g1`` and ``g2`` (elliptical beam) and ``log_r_k`` (floats, arrays or draws).
    x_star_nominal, y_star_nominal : float
        The nominal beam centre (rad) that ``dx_arcmin``, ``dy_arcmin`` offset.
    xp : module
        The array module: :mod:`numpy`, :mod:`jax.numpy`, or :mod:`math` for floats.

    Returns
    -------
    dict
        ``sigma_arcmin``, ``x_star``, ``y_star``; ``r_k_mk`` where ``nat`` has
        ``log_r_k``; ``r`` and ``eps_deg`` where it has ``g1``.
    """
    out = {
        "sigma_arcmin": xp.exp(nat["log_sigma"]),
        "x_star": x_star_nominal + nat["dx_arcmin"] * RAD_PER_ARCMIN,
        "y_star": y_star_nominal + nat["dy_arcmin"] * RAD_PER_ARCMIN,
    }
    if "log_r_k" in nat:
        out["r_k_mk"] = xp.exp(nat["log_r_k"])
    if "g1" in nat:
        atan2 = math.atan2 if xp is math else xp.arctan2
        out["r"] = xp.exp(_eta(nat["g1"], nat["g2"], xp))
        out["eps_deg"] = xp.degrees(0.5 * atan2(nat["g2"], nat["g1"]))
    return out


def natural(rep: dict, x_star_nominal: float, y_star_nominal: float) -> dict:
    """Natural beam parameters (floats) of reported ones, the inverse of :func:`reported`.

    Parameters
    ----------
    rep : dict
        ``sigma_arcmin``, ``x_star``, ``y_star`` and, for an elliptical beam, ``r``
        and ``eps_deg`` (floats).
    x_star_nominal, y_star_nominal : float
        The nominal beam centre (rad).

    Returns
    -------
    dict
        ``dx_arcmin``, ``dy_arcmin``, ``log_sigma`` and, where ``rep`` has ``r``,
        ``g1`` and ``g2``.
    """
    out = {
        "dx_arcmin": (rep["x_star"] - x_star_nominal) / RAD_PER_ARCMIN,
        "dy_arcmin": (rep["y_star"] - y_star_nominal) / RAD_PER_ARCMIN,
        "log_sigma": math.log(rep["sigma_arcmin"]),
    }
    if "r" in rep:
        eta = math.log(rep["r"])
        out["g1"] = eta * math.cos(2 * math.radians(rep["eps_deg"]))
        out["g2"] = eta * math.sin(2 * math.radians(rep["eps_deg"]))
    return out
