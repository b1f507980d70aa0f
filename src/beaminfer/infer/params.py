"""The fitted parameters: natural (sampler) coordinates and the paper's reported ones.

Natural coordinates, all O(1) and unconstrained:
``dx_arcmin``, ``dy_arcmin`` (centroid offsets from the nominal x*, y*),
``log_sigma`` (ln of sigma in arcmin), ``g1``, ``g2`` (ln r times cos 2 eps,
sin 2 eps: no wall at r = 1 and epsilon's 180 deg period built in), and
``log_r_k`` (ln of r_k in mK, one per transit). Reported (paper convention):
sigma_arcmin, r = exp(sqrt(g1^2 + g2^2)) >= 1, eps_deg = 1/2 atan2(g2, g1) in
(-90, 90], x_star, y_star, r_k_mk.
"""

from __future__ import annotations

from beaminfer.constants import RAD_PER_ARCMIN

BEAM_NAMES = {
    "elliptical": ("dx_arcmin", "dy_arcmin", "log_sigma", "g1", "g2"),
    "circular": ("dx_arcmin", "dy_arcmin", "log_sigma"),
}
REPORTED = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk")


def reported(nat: dict, x_star_nominal: float, y_star_nominal: float, xp):
    """Reported parameters from natural ones (works on numpy, jax arrays or draws)."""
    out = {
        "sigma_arcmin": xp.exp(nat["log_sigma"]),
        "x_star": x_star_nominal + nat["dx_arcmin"] * RAD_PER_ARCMIN,
        "y_star": y_star_nominal + nat["dy_arcmin"] * RAD_PER_ARCMIN,
        "r_k_mk": xp.exp(nat["log_r_k"]),
    }
    if "g1" in nat:
        eta = xp.sqrt(nat["g1"] ** 2 + nat["g2"] ** 2)
        out["r"] = xp.exp(eta)
        out["eps_deg"] = xp.degrees(0.5 * xp.arctan2(nat["g2"], nat["g1"]))
    return out
