"""Rank statistics of an SBC ensemble: chi2 uniformity, ECDF bands, interval coverage.

Ranks r in {0, ..., L} of the truth among L thinned posterior draws are uniform
for a calibrated posterior (Talts et al. 2018). The ECDF-difference plot and its
simultaneous band follow Sailynoja, Burkner & Vehtari (2022): under uniformity
the ECDF of the N fractional ranks at z_i is Binomial(N, z_i)/N, and the band is
the set of pointwise binomial intervals at a level gamma chosen by simulation so
that the whole curve stays inside with probability 1 - alpha.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def chi2_uniformity(ranks, n_ranks: int, n_bins: int | None = None, edges=None) -> dict:
    """Pearson chi2 test of ranks in 0..L against the discrete uniform distribution.

    The L + 1 rank values are split into ``n_bins`` bins of (nearly) equal size
    (default: about N/5 expected per bin, at most 20, at least 2); expected counts
    are proportional to the number of rank values in each bin. ``edges`` (bin
    edges on 0..L+1) overrides the equal bins.
    """
    r = np.asarray(ranks, dtype=int)
    n = r.size
    if n == 0:
        return {"chi2": math.nan, "dof": 0, "p_value": math.nan, "n_bins": 0}
    if edges is None:
        if n_bins is None:
            n_bins = int(np.clip(n // 5, 2, 20))
        n_bins = min(n_bins, n_ranks + 1)
        edges = np.round(np.linspace(0, n_ranks + 1, n_bins + 1)).astype(int)
    edges = np.asarray(edges, dtype=int)
    n_bins = edges.size - 1
    observed = np.histogram(r, bins=edges)[0]
    expected = n * np.diff(edges) / (n_ranks + 1)
    chi2 = float(np.sum((observed - expected) ** 2 / expected))
    dof = n_bins - 1
    return {
        "chi2": chi2,
        "dof": dof,
        "p_value": float(stats.chi2.sf(chi2, dof)),
        "n_bins": n_bins,
        "observed": observed.tolist(),
        "expected": expected.tolist(),
    }


def tail_edges(n_ranks: int, tail: float = 0.05) -> np.ndarray:
    """Bins: the lowest and highest ~5 % of the rank values and the rest between.

    An over-confident posterior fills the tails, an under-confident one empties them.
    For L = 19 these are {0}, {1..18}, {19}.
    """
    w = max(1, round((n_ranks + 1) * tail))
    return np.array([0, w, n_ranks + 1 - w, n_ranks + 1])


def fractional_ranks(ranks, n_ranks: int) -> np.ndarray:
    """Ranks mapped to (0, 1): (r + 1/2) / (L + 1)."""
    return (np.asarray(ranks, dtype=float) + 0.5) / (n_ranks + 1)


def ecdf_difference(ranks, n_ranks: int, n_points: int = 0):
    """(z, ECDF(z) - z) of the fractional ranks on a grid z in (0, 1)."""
    u = np.sort(fractional_ranks(ranks, n_ranks))
    k = n_points or min(len(u), n_ranks + 1)
    z = np.arange(1, k + 1) / k if k else np.zeros(0)
    ecdf = np.searchsorted(u, z, side="right") / max(len(u), 1)
    return z, ecdf - z


def simultaneous_band(
    n: int, n_points: int, alpha: float = 0.05, n_sim: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Simultaneous 1 - alpha band of the ECDF difference of ``n`` uniform draws.

    Returns (z, lower, upper, gamma): lower/upper are ECDF - z bounds at z =
    1/K ... 1, gamma the adjusted pointwise level (Sailynoja et al. 2022, Sect.
    2.2, by simulation: gamma is the alpha-quantile of the smallest pointwise
    two-sided binomial tail probability over the grid).
    """
    rng = np.random.default_rng(seed)
    z = np.arange(1, n_points + 1) / n_points
    u = rng.uniform(size=(n_sim, n))
    counts = np.stack([np.sum(u <= zi, axis=1) for zi in z], axis=1)  # (n_sim, K)
    cdf = stats.binom.cdf(counts, n, z)
    sf = stats.binom.sf(counts - 1, n, z)  # P(X >= k)
    tail = 2.0 * np.minimum(cdf, sf)
    gamma = float(np.quantile(np.min(tail, axis=1), alpha))
    lo = stats.binom.ppf(gamma / 2, n, z) / n - z
    hi = stats.binom.ppf(1 - gamma / 2, n, z) / n - z
    return z, lo, hi, gamma


def outside_band(ranks, n_ranks: int, alpha: float = 0.05) -> bool:
    """True when the ECDF difference leaves the simultaneous 1 - alpha band."""
    z, d = ecdf_difference(ranks, n_ranks)
    if z.size == 0:
        return False
    _, lo, hi, _ = simultaneous_band(len(ranks), z.size, alpha)
    return bool(np.any(d < lo - 1e-12) | np.any(d > hi + 1e-12))


def coverage(inside) -> dict:
    """Observed coverage k/n with its binomial (Wilson 68 %) interval and standard error."""
    x = np.asarray(inside, dtype=bool)
    n, k = int(x.size), int(x.sum())
    if n == 0:
        return {"n": 0, "k": 0, "coverage": math.nan, "error": math.nan}
    p = k / n
    zc = 1.0
    den = 1 + zc**2 / n
    centre = (p + zc**2 / (2 * n)) / den
    half = zc * math.sqrt(p * (1 - p) / n + zc**2 / (4 * n**2)) / den
    return {
        "n": n,
        "k": k,
        "coverage": p,
        "error": math.sqrt(max(p * (1 - p), 1.0 / n) / n),
        "wilson68": [centre - half, centre + half],
    }


def coverage_p_value(k: int, n: int, nominal: float) -> float:
    """Two-sided exact binomial test of k covered out of n against the nominal level."""
    if n == 0:
        return math.nan
    return float(stats.binomtest(k, n, nominal).pvalue)
