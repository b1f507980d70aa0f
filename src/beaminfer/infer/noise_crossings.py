"""The full-rate correlated-noise likelihood of the sampler: each planet crossing
conditioned on its off-beam surroundings (docs/noise.md, "Full-rate TODs").

What informs the beam in a full-rate TOD (every-circle simulation, imported data) are a
few short crossings of the planet; everywhere else the model is 0 for every plausible
parameter (:meth:`beaminfer.infer.models.BeamModel.whiten` prunes those samples, P) and
their residuals r_P = obs_P are fixed numbers. The exact likelihood is then

    ln p(r) = ln p(r_P) + ln N(r_K | C_KP C_PP^-1 r_P, C_KK - C_KP C_PP^-1 C_PK),

the first term a constant. Here the kept samples K are cut into crossings (runs of kept
samples in time order, joined across gaps shorter than ``join_s``), and each crossing X
is conditioned on a context S_X of off-beam samples around it instead of on all of P:
the nearest ``near`` samples of P on each side, then ``far`` more spread geometrically
out to ``context_s`` (the slow 1/f part is smooth, so sparse far samples carry what the
dense ones would). With C the white + sum-of-OU covariance of the TOD's noise
(:func:`beaminfer.infer.noise_cov.ring_block_covariance`, raw: N = 1), each crossing gets

    mu_X = C_XS C_SS^-1 r_S,   C_X = C_XX - C_XS C_SS^-1 C_SX,   C_X = L_X L_X^T,

computed once in numpy; the crossings are taken as independent given their contexts
(what correlates two crossings a minute apart given the samples between them is left
out). The arrays have the layout of :func:`beaminfer.infer.noise_cov.ring_whiteners`
(one "ring" per crossing), so the traced likelihood is the same one small matrix
product per crossing (:func:`beaminfer.infer.noise_cov.block_loglike`): NUTS gradients
run over the in-beam samples only, O(sum_X n_X^2), while the MAP fit keeps the exact
O(N) series (:mod:`beaminfer.infer.quasisep`).

:func:`conditional_loglike_dense` is the same likelihood by a plain dense computation
(the tests compare it with scipy's multivariate normal on a small case) and
:func:`crossings` the cut.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg import solve_triangular as solve_triangular_np

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.instrument.noise_psd import noise_covariance
from beaminfer.runtime import single_threaded_blas


class CrossingsTooLong(BeamInferError):
    """A crossing block (crossings without enough off-beam samples between) is too long."""


#: crossings closer than this (s) in time are one block
JOIN_S = 2.0
#: off-beam samples taken on each side of a crossing: the nearest ones
NEAR = 192
#: ... and this many more, spread geometrically out to CONTEXT_S
FAR = 64
#: crossings fewer off-beam samples than this apart are one block (merge_unscreened): a
#: TOD of in-patch arcs only (60 s apart, ~20 off-beam samples each side) cut at a screen
#: of 8 moves MAP means by up to 2.3 sd (benchmarks/bench_crossings_screen.py)
SCREEN = 192
#: the farthest context sample (s) on each side
CONTEXT_S = 600.0

#: the largest crossing block (samples); beyond it the exact O(N) series is used
MAX_BLOCK = 5000
#: the most entries of the padded factors (blocks x longest^2: 200 MB); beyond, the series
MAX_ENTRIES = 25_000_000

#: the name of this likelihood in products and reports
NAME = "crossings conditioned on their off-beam context"


def crossings(t_kept_s: np.ndarray, join_s: float = JOIN_S) -> list[np.ndarray]:
    """Index arrays (into the time-sorted kept samples) of the crossings.

    Parameters
    ----------
    t_kept_s : ndarray
        The kept samples' times (s), sorted.
    join_s : float
        Runs closer than this in time are one crossing.

    Returns
    -------
    list of ndarray
        One index array per crossing, in time order.
    """
    if t_kept_s.size == 0:
        return []
    cut = np.flatnonzero(np.diff(t_kept_s) > join_s) + 1
    return np.split(np.arange(t_kept_s.size), cut)


def _side(idx_sorted: np.ndarray, near: int, far: int) -> np.ndarray:
    """The context samples of one side: ``idx_sorted`` nearest first; near + geometric far."""
    n = idx_sorted.size
    if n <= near + far:
        return idx_sorted
    steps = np.unique(np.round(np.geomspace(near, n - 1, far)).astype(int))
    return idx_sorted[np.r_[np.arange(near), steps]]


def context_of(
    t_sorted: np.ndarray,
    kept_sorted: np.ndarray,
    lo_s: float,
    hi_s: float,
    *,
    near: int = NEAR,
    far: int = FAR,
    context_s: float = CONTEXT_S,
) -> np.ndarray:
    """Positions (time-sorted) of a crossing's context: off-beam samples either side of it.

    Parameters
    ----------
    t_sorted : ndarray
        All samples' times (s), sorted.
    kept_sorted : ndarray of bool
        The kept (in-beam) samples, same order.
    lo_s, hi_s : float
        The crossing's first and last time.
    near, far, context_s
        See the module docstring.

    Returns
    -------
    ndarray of int
        Sorted positions.
    """
    a = int(np.searchsorted(t_sorted, lo_s - context_s, "left"))
    b = int(np.searchsorted(t_sorted, lo_s, "left"))
    c = int(np.searchsorted(t_sorted, hi_s, "right"))
    d = int(np.searchsorted(t_sorted, hi_s + context_s, "right"))
    left = np.arange(b - 1, a - 1, -1)
    left = left[~kept_sorted[left]]
    right = np.arange(c, d)
    right = right[~kept_sorted[right]]
    return np.sort(np.r_[_side(left, near, far), _side(right, near, far)])


def merge_unscreened(groups: list[np.ndarray], near: int = SCREEN) -> list[np.ndarray]:
    """Join consecutive crossings that fewer than ``near`` off-beam samples separate.

    A crossing is taken as independent of the others given its context; that holds
    where dense off-beam samples lie between them (they fix the slow noise there), not
    where two crossings are nearly adjacent in the time-ordered samples (a TOD that
    holds only in-patch arcs): such crossings are one block.

    Parameters
    ----------
    groups : list of ndarray
        Positions (time-sorted, into all the samples) of each crossing, in time order.
    near : int
        The off-beam samples needed between two blocks.

    Returns
    -------
    list of ndarray
        The blocks.
    """
    out: list[np.ndarray] = []
    for g in groups:
        if out and g[0] - out[-1][-1] - 1 < near:
            out[-1] = np.r_[out[-1], g]
        else:
            out.append(g)
    return out


def crossing_whiteners(
    spec, time_s, keep, fixed_resid, max_block: int = MAX_BLOCK, **context
) -> dict:
    """The per-crossing conditional factors, in :func:`~beaminfer.infer.noise_cov.ring_whiteners`'
    layout.

    Parameters
    ----------
    spec : NoiseSpec
        The fixed noise parameters (raw: ``n_circles`` 1).
    time_s : array, shape (n,)
        Every sample's time (s), in the data's order.
    keep : array of int
        Positions (into the n samples) of the likelihood's samples, in the order of the
        likelihood's arrays.
    fixed_resid : array, shape (n,)
        The residuals of the samples (the not-kept ones are conditioned on).
    max_block : int
        The longest block allowed (:func:`merge_unscreened`); the padded factors may
        hold at most :data:`MAX_ENTRIES` entries.
    **context
        ``near``, ``far``, ``context_s``, ``join_s`` (module docstring) and ``screen``
        (:data:`SCREEN`).

    Returns
    -------
    dict of numpy arrays
        ``w_index``, ``w_mask``, ``w_inv``, ``w_shift``, ``w_half_logdet``, ``w_count``:
        one row per crossing, and ``w_prec`` (the conditional precision C_X^-1 =
        L_X^-T L_X^-1, for the sampler's one-product log-likelihood,
        :func:`~beaminfer.infer.noise_cov.block_loglike`); rows and columns padded to
        :func:`shape_bucket` (a pad row has ``w_count`` 0 and zero factors).

    Raises
    ------
    BeamInferError
        When no sample is kept.
    CrossingsTooLong
        When a block is longer than ``max_block``, or the factors too large.
    """
    join_s = context.pop("join_s", JOIN_S)
    screen = context.pop("screen", SCREEN)
    t = np.asarray(time_s, dtype=float)
    keep = np.asarray(keep)
    if keep.size == 0:
        raise BeamInferError("no sample near the beam: nothing for the crossings' likelihood")
    r = np.asarray(fixed_resid, dtype=float)
    order = np.argsort(t, kind="stable")
    t_sorted = t[order]
    rank = np.empty(t.size, dtype=np.int64)
    rank[order] = np.arange(t.size)
    kept_sorted = np.zeros(t.size, bool)
    kept_sorted[rank[keep]] = True
    # the likelihood array's position of each sorted kept sample
    pos_sorted = np.full(t.size, -1)
    pos_sorted[rank[keep]] = np.arange(keep.size)
    k_sorted = np.flatnonzero(kept_sorted)
    groups = merge_unscreened([k_sorted[g] for g in crossings(t_sorted[k_sorted], join_s)], screen)
    big = max(g.size for g in groups)
    if big > max_block or len(groups) * big * big > MAX_ENTRIES:
        raise CrossingsTooLong(
            f"a block of {big} samples near the planet with fewer than {screen} off-beam "
            f"samples between its crossings (at most {max_block}, and {len(groups)} blocks "
            f"x {big}^2 at most {MAX_ENTRIES:.3g} entries): the exact series is used"
        )
    m = shape_bucket(max(g.size for g in groups))
    n_x = shape_bucket(len(groups))
    out = {
        "w_index": np.zeros((n_x, m), np.int32),
        "w_mask": np.zeros((n_x, m)),
        "w_inv": np.zeros((n_x, m, m)),
        "w_prec": np.zeros((n_x, m, m)),
        "w_shift": np.zeros((n_x, m)),
        "w_half_logdet": np.zeros(n_x),
        "w_count": np.zeros(n_x),
    }
    contexts = [
        context_of(t_sorted, kept_sorted, t_sorted[g[0]], t_sorted[g[-1]], **context)
        for g in groups
    ]
    kernel = _GridKernel(spec, t_sorted, groups, contexts)
    r_sorted = r[order]
    with single_threaded_blas():  # many small factorisations
        for x, (g, s) in enumerate(zip(groups, contexts, strict=True)):
            chol, shift = _conditional(kernel, g, s, r_sorted)
            j = g.size
            inv = solve_triangular_np(chol, np.eye(j), lower=True)
            out["w_index"][x, :j] = pos_sorted[g]
            out["w_mask"][x, :j] = 1.0
            out["w_inv"][x, :j, :j] = inv
            out["w_prec"][x, :j, :j] = inv.T @ inv
            out["w_shift"][x, :j] = shift
            out["w_half_logdet"][x] = float(np.sum(np.log(np.diag(chol))))
            out["w_count"][x] = j
    return out


def shape_bucket(n: int) -> int:
    """``n`` rounded up to the next of 4, 8, ..., 32, 36, ..., 64, 72, ... (steps of 4
    to 32, then an eighth of the power of two below ``n``).

    The crossings' factors of transits of similar size get the same shapes, so they
    share one compiled sampler (an SBC ensemble compiles a few programs, not one per
    simulation), with fewer than 4 (up to 32) or 12.5 % padded rows or columns, zero
    in every factor.
    """
    n = max(int(n), 1)
    if n <= 32:
        return -(-n // 4) * 4
    step = 2 ** (n.bit_length() - 1) // 8
    return -(-n // step) * step


class _GridKernel:
    """The raw covariance of samples of one TOD, its kernel evaluated once per lag.

    On a regular time grid (every lag a whole number of samples to 1e-6) the kernel
    is evaluated once on lags 0..max over all crossings and their contexts and
    gathered per crossing; otherwise :func:`raw_covariance` per crossing.
    """

    def __init__(self, spec, t_sorted, groups, contexts):
        self.spec, self.t = spec, t_sorted
        self.table = None
        rate = spec.sample_rate_hz
        if not math.isfinite(rate) or t_sorted.size == 0:
            return
        q = (t_sorted - t_sorted[0]) * rate
        k = np.rint(q)
        if not np.all(np.abs(q - k) < 1e-6):
            return
        self.k = k.astype(np.int64)
        span = max(
            int(self.k[np.r_[g, s]].max() - self.k[np.r_[g, s]].min())
            for g, s in zip(groups, contexts, strict=True)
        )
        grid = np.arange(span + 1) / rate
        self.table = noise_covariance(
            grid, spec.rates, spec.variances, spec.sigma_mk**2, 1, spec.period_s
        )

    def covariance(self, pos) -> np.ndarray:
        """C (mK^2) of the samples at time-sorted positions ``pos``."""
        if self.table is None:
            return raw_covariance(self.spec, self.t[pos])
        k = self.k[pos]
        return self.table[np.abs(k[:, None] - k[None, :])]


def raw_covariance(spec, t_s) -> np.ndarray:
    """The raw (N = 1) white + sum-of-OU covariance of samples at times ``t_s``.

    On a regular grid (every lag a whole number of samples to 1e-6) the kernel is
    evaluated once per lag 0..max and gathered; otherwise per distinct lag
    (:func:`beaminfer.infer.noise_cov.ring_block_covariance`, the same kernel).

    Parameters
    ----------
    spec : NoiseSpec
        The noise parameters.
    t_s : ndarray, shape (n,)
        The times (s).

    Returns
    -------
    ndarray, shape (n, n)
        C (mK^2).
    """
    from beaminfer.infer.noise_cov import ring_block_covariance

    t = np.asarray(t_s, dtype=float)
    q = (t - t[0]) * spec.sample_rate_hz
    k = np.rint(q)
    if not (math.isfinite(spec.sample_rate_hz) and np.all(np.abs(q - k) < 1e-6)):
        return ring_block_covariance(spec, t)
    k = k.astype(np.int64)
    lag = np.abs(k[:, None] - k[None, :])
    grid = np.arange(int(lag.max()) + 1) / spec.sample_rate_hz
    kern = noise_covariance(grid, spec.rates, spec.variances, spec.sigma_mk**2, 1, spec.period_s)
    return kern[lag]


def _conditional(kernel, g, s, r_sorted):
    """(L_X, mu_X) of one crossing ``g`` given its context ``s`` (time-sorted positions)."""
    cov = kernel.covariance(np.r_[g, s])
    j = g.size
    c_xx = cov[:j, :j]
    shift = np.zeros(j)
    if s.size:
        c_xs, c_ss = cov[:j, j:], cov[j:, j:]
        gain = cho_solve(cho_factor(c_ss, lower=True), c_xs.T).T
        c_xx = c_xx - gain @ c_xs.T
        shift = gain @ r_sorted[s]
    return np.linalg.cholesky(0.5 * (c_xx + c_xx.T)), shift


def conditional_loglike_dense(cov, resid, kept, context) -> float:
    """ln N(r_K | C_KS C_SS^-1 r_S, C_KK - C_KS C_SS^-1 C_SK) by dense linear algebra.

    Parameters
    ----------
    cov : ndarray, shape (n, n)
        The noise covariance of all the samples.
    resid : ndarray, shape (n,)
        Residuals.
    kept, context : ndarray of int
        K and S (positions).

    Returns
    -------
    float
        The conditional log-density (no factorisation shared with the traced path).
    """
    c_kk = cov[np.ix_(kept, kept)]
    c_ks = cov[np.ix_(kept, context)]
    c_ss = cov[np.ix_(context, context)]
    mean = c_ks @ np.linalg.solve(c_ss, resid[context])
    c = c_kk - c_ks @ np.linalg.solve(c_ss, c_ks.T)
    d = resid[kept] - mean
    sign, logdet = np.linalg.slogdet(c)
    if sign <= 0:
        raise BeamInferError("the conditional covariance is not positive definite")
    return float(
        -0.5 * d @ np.linalg.solve(c, d) - 0.5 * logdet - 0.5 * d.size * math.log(2 * math.pi)
    )


def is_full_rate(model) -> bool:
    """True where a model's correlated likelihood is the full-rate one (not ring blocks).

    Parameters
    ----------
    model : BeamModel
        The model.

    Returns
    -------
    bool
        Correlated noise and every transit sampled at the full rate (every circle,
        imported, continuous scan).
    """
    return model.noise == "correlated" and all(s.sampling != "ring" for s in model.noise_specs)


def crossing_objective(model, whitened) -> tuple:
    """(residuals, Jacobian) of the MAP fit on the crossings' likelihood, jitted.

    The residuals are each crossing's whitened residuals L_X^-1 (r_X - mu_X) (zero at
    the pads) of every transit, then the prior's (theta - mean) / sd: least squares on
    them is the MAP of the crossings' likelihood (its log-determinant is a constant).

    Parameters
    ----------
    model : BeamModel
        The model (its priors and layout).
    whitened : BeamModel
        ``model.whiten(...)``: its ``likelihood_arrays`` hold the crossings' factors.

    Returns
    -------
    tuple of callables
        ``vec -> residuals``, ``vec -> Jacobian`` (numpy in, JAX out); the number of
        data rows is ``sum(w_mask.size)``.
    """
    import jax
    import jax.numpy as jnp

    from beaminfer.infer.noise_cov import block_whiten

    mean, sd = model.prior_vectors()
    consts = (whitened.likelihood_arrays, jnp.asarray(mean), jnp.asarray(sd))

    def residuals(vec, c):
        arrays, mean_j, sd_j = c
        mods = model.model_signal(vec, arrays)
        data = [block_whiten(a, a["obs"] - m).ravel() for a, m in zip(arrays, mods, strict=True)]
        return jnp.concatenate([*data, (vec - mean_j) / sd_j])

    res_j = jax.jit(residuals)
    jac_j = jax.jit(jax.jacfwd(residuals))
    return (lambda v: res_j(jnp.asarray(v), consts), lambda v: jac_j(jnp.asarray(v), consts))


#: the locating fit's radius, in the prior's widest beam sigmas (the sampler's pruning
#: reaches 1.3 x 7.4 = 9.6 sigmas of the MAP beam)
LOCATE_SIGMAS = 12.5


def locating_model(model):
    """A white model of the samples near the planet only, to locate the crossings fast.

    The samples kept lie within LOCATE_SIGMAS of the prior's widest beam (the median
    sigma times e^{3 sigma_log_sd}, times sqrt(r) for r = e^{3 ln_r_sd}) plus 5 prior sds
    of the centroid, from the prior's centroid. Elsewhere the model is 0 for every beam the
    prior allows, so these samples' white MAP is that of all samples.

    Parameters
    ----------
    model : BeamModel
        The full model.

    Returns
    -------
    BeamModel
        A white model of the same kind and priors on the kept samples (``model`` itself
        made white where nothing is left out).
    """
    p = model.priors
    s_hi = p.sigma_median_arcmin * math.exp(3 * p.sigma_log_sd + 1.5 * p.ln_r_sd)
    radius = (LOCATE_SIGMAS * s_hi + 5 * p.centroid_sd_arcmin) * RAD_PER_ARCMIN
    cx = model.x_star_nominal + model.prior.mean["dx_arcmin"] * RAD_PER_ARCMIN
    cy = model.y_star_nominal + model.prior.mean["dy_arcmin"] * RAD_PER_ARCMIN
    transits = []
    for t in model.transits:
        idx = np.flatnonzero(np.hypot(t.x_t - cx, t.y_t - cy) < radius)
        if idx.size == 0:
            idx = np.arange(t.n)
        transits.append(
            dataclasses.replace(
                t,
                x_t=t.x_t[idx],
                y_t=t.y_t[idx],
                dist_corr=t.dist_corr[idx],
                obs_mk=t.obs_mk[idx],
                ring=t.ring[idx],
                jac=t.jac[:, idx],
                smear=t.smear[:, idx],
                time_s=None if t.time_s is None else t.time_s[idx],
            )
        )
    return dataclasses.replace(
        model,
        transits=transits,
        noise="white",
        noise_factors=None,
        likelihood_arrays=None,
        whitening=None,
    )
