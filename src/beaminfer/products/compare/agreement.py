"""Do two beam models report the same thing? Their derived products, draw by draw.

Two products of a beam posterior are consumed downstream:

- the window function B_l^2 (:mod:`beaminfer.products.window`: the azimuthally
  symmetrised window about the beam's centroid, closed form or Hankel transform), at
  every l up to where the reference model's median B_l^2 falls to
  :data:`~beaminfer.products.window.compute.BL2_FLOOR` (1e-3);
- the beam-integrated amplitude r_k Omega_sphere of each transit (the planet's flux over
  the beam's peak response: T_b is proportional to it, ``products.budget``).

A simpler model *agrees* with a reference (the kept model: the richest LOO-equivalent
one, :func:`beaminfer.products.compare.select_model`) when its posterior median of each
product lies inside the reference's central 95 % interval of it, at every l and for every
transit. The comparison records it for each simpler LOO-equivalent model: where models
the transit cannot tell apart report different windows, and by how much. (Until
2026-12-16 the selection kept the simplest agreeing model; over simulations its window
covered the truth far less often than the richest model's, docs/window.md.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from beaminfer.beams import shapelets
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.products.budget.draws import sphere_factor
from beaminfer.products.window.compute import (
    draw_windows,
    first_below,
    needed_lmax,
    shape_coordinates,
    sky_sigmas,
)
from beaminfer.products.window.read import posterior_draws

#: Central interval of the reference that the simpler model's median must lie in.
AGREEMENT_QUANTILES = (0.025, 0.975)
#: Most posterior draws a product is computed from (evenly thinned beyond).
MAX_DRAWS = 1000
#: lmax computed: this factor times the l where the Gaussian part's B_l^2 reaches 1e-3.
LMAX_MARGIN = 1.5


@dataclass(frozen=True)
class Products:
    """Quantiles of a posterior's derived products (:func:`derived_products`).

    Attributes
    ----------
    bl2 : numpy.ndarray, shape (3, lmax + 1)
        The 2.5, 50 and 97.5 % points of B_l^2 over the draws.
    flux : numpy.ndarray, shape (3, n_transits)
        The same of r_k Omega_sphere (mK sr) per transit.
    l_floor : int
        First l whose median B_l^2 is at most 1e-3 (lmax if none).
    """

    bl2: np.ndarray
    flux: np.ndarray
    l_floor: int


def _thin(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, MAX_DRAWS)).round().astype(int))


def _flux(post, draws, keep: np.ndarray) -> np.ndarray:
    """r_k Omega_sphere per kept draw and transit (the Gaussian or the hermite beam's Omega)."""
    rk = np.asarray(post["r_k_mk"].values, dtype=np.float64)
    rk = rk.reshape(-1, int(np.prod(rk.shape[2:], dtype=int)))[keep]
    sig = draws.sigma_arcmin[keep]
    x0, y0 = draws.x_star[keep], draws.y_star[keep]
    if draws.order:
        g1, g2 = shape_coordinates(draws.r[keep], draws.eps_deg[keep])
        coeffs = {k: v[keep] for k, v in draws.coeffs.items()}
        omega = shapelets.sphere_solid_angle_sr(
            sig * RAD_PER_ARCMIN, g1, g2, x0, y0, coeffs, draws.order
        )[0]
    else:
        fac = sphere_factor(sig, x0, y0, draws.r[keep], draws.eps_deg[keep])
        omega = 2.0 * math.pi * (sig * RAD_PER_ARCMIN) ** 2 * fac
    return rk * np.asarray(omega)[:, None]


def derived_products(idata, label: str = "posterior") -> Products:
    """The window B_l^2 and the beam-integrated amplitude of a posterior, as quantiles.

    Parameters
    ----------
    idata : arviz.InferenceData
        A beam posterior with ``r_k_mk`` and the beam parameters (any model
        :func:`beaminfer.products.window.read.posterior_draws` reads).
    label : str
        Its name in error messages.

    Returns
    -------
    Products
        At most :data:`MAX_DRAWS` evenly spaced draws, lmax :data:`LMAX_MARGIN` times
        the 1e-3 point of the median Gaussian part's window.
    """
    draws = posterior_draws(idata, label)
    keep = _thin(draws.n_draws)
    x0, y0 = float(np.mean(draws.x_star)), float(np.mean(draws.y_star))
    med = [float(np.median(v)) for v in (draws.sigma_arcmin, draws.r, draws.eps_deg)]
    lmax = int(math.ceil(LMAX_MARGIN * needed_lmax(*sky_sigmas(*med, x0, y0))))
    beam = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")
    thin = replace(
        draws,
        **{k: getattr(draws, k)[keep] for k in beam},
        coeffs={k: v[keep] for k, v in draws.coeffs.items()},
    )
    q = (AGREEMENT_QUANTILES[0], 0.5, AGREEMENT_QUANTILES[1])
    bl2 = np.quantile(draw_windows(thin, lmax) ** 2, q, axis=0)
    flux = np.quantile(_flux(idata.posterior, draws, keep), q, axis=0)
    floor = first_below(bl2[1])
    return Products(bl2, flux, lmax if floor is None else int(floor))


def multipole_runs(ells) -> list[list[int]]:
    """Consecutive runs [first, last] of sorted multipoles.

    Parameters
    ----------
    ells : sequence of int
        Increasing multipoles.

    Returns
    -------
    list of [int, int]
        ``[1, 2, 3, 7]`` gives ``[[1, 3], [7, 7]]``.
    """
    runs: list[list[int]] = []
    for x in (int(v) for v in ells):
        if runs and x == runs[-1][1] + 1:
            runs[-1][1] = x
        else:
            runs.append([x, x])
    return runs


def agreement(simple: Products, reference: Products) -> dict:
    """Whether a simpler model's products lie inside a reference model's 95 % intervals.

    Parameters
    ----------
    simple, reference : Products
        :func:`derived_products` of the two models (the same transits).

    Returns
    -------
    dict
        ``agrees`` (bool), ``l_checked`` (1 ... the reference's ``l_floor``),
        ``bl2_outside`` (how many of those l have the simple median outside the band),
        ``bl2_outside_ranges`` ([first, last] runs), ``bl2_max_rel_diff`` (largest
        |median / reference median - 1| there), ``flux_rel_diff`` (per transit) and
        ``flux_outside`` (bool).
    """
    top = min(reference.l_floor, simple.bl2.shape[1] - 1, reference.bl2.shape[1] - 1)
    ell = slice(1, top + 1)
    lo, mid, hi = reference.bl2[:, ell]
    m = simple.bl2[1, ell]
    out = np.nonzero((m < lo) | (m > hi))[0] + 1
    f_lo, f_mid, f_hi = reference.flux
    f = simple.flux[1]
    flux_out = bool(np.any((f < f_lo) | (f > f_hi)))
    return {
        "agrees": bool(out.size == 0 and not flux_out),
        "l_checked": [1, int(top)],
        "bl2_outside": int(out.size),
        "bl2_outside_ranges": multipole_runs(out),
        "bl2_max_rel_diff": float(np.max(np.abs(m / mid - 1.0))),
        "flux_rel_diff": [float(x) for x in f / f_mid - 1.0],
        "flux_outside": flux_out,
    }


def describe(record: dict) -> str:
    """One line for a simpler model's entry of the selection's ``agreement`` record.

    Parameters
    ----------
    record : dict
        :func:`agreement`'s result, or ``{"unavailable": why}``.

    Returns
    -------
    str
        "agrees ...", "differs: ..." (where its median B_l^2 leaves the reference's band,
        whether its r_k Omega does) or "no derived products (...)".
    """
    if "unavailable" in record:
        return f"no derived products ({record['unavailable']})"
    if record["agrees"]:
        return "agrees: window and r_k Omega inside the reference's 95 % intervals"
    runs = ", ".join(f"{a}-{b}" for a, b in record["bl2_outside_ranges"][:4]) or "none"
    flux = "outside" if record["flux_outside"] else "inside"
    return f"differs: median B_l^2 outside its 95 % band at l = {runs}; r_k Omega {flux}"
