"""Correlated-noise likelihood building blocks: pure JAX functions (docs/noise.md).

The noise of one ring's in-patch samples (ring mode: each sample the mean of the N
circles of the pointing period at one spin phase; every-circle mode: N = 1) is a
zero-mean Gaussian with covariance

    C_ab = sigma^2 [a == b] + sum_j v_j K_j(t_a - t_b),

sigma the white rms per output sample (sigma_raw = sigma sqrt(N) per raw sample),
v_j the OU variances of the raw 1/f PSD P(f) = P_w (1 + (f_knee/f)^slope),
P_w = 2 sigma_raw^2 / f_s, and K_j the ring-averaged OU correlation of
:func:`beaminfer.instrument.noise_psd.ring_kernel`:

    K_j(D) = [N e^{-l_j |D|} + S_N(e^{-l_j T}) (e^{-l_j (T - |D|)} + e^{-l_j (T + |D|)})] / N^2.

With L the Cholesky factor (C = L L^T), the Gaussian log-likelihood of residuals r
(n values) is

    ln p(r) = -1/2 |L^-1 r|^2 - sum_i ln L_ii - n/2 ln(2 pi).

A per-ring offset b ~ N(0, s^2) added to every sample (the destriping view),
marginalised analytically: C' = C + s^2 1 1^T, and by Sherman-Morrison with
u = L^-1 1, w = L^-1 r,

    r^T C'^-1 r = |w|^2 - s^2 (u.w)^2 / (1 + s^2 |u|^2),
    ln det C' = ln det C + ln(1 + s^2 |u|^2).

Every function is differentiable with ``jax.grad`` in the residuals and in the noise
parameters; the OU rates are fixed numbers (:func:`ou_rates`).

With the noise parameters fixed (:class:`NoiseSpec`, from the TOD's attributes or a
``beaminfer noise`` estimate), :func:`ring_whiteners` precomputes in numpy, once, each
ring's inverse Cholesky factor, padded to a common length with masked entries, so that
the traced likelihood costs one small matrix product per ring (:func:`block_whiten`,
:func:`block_loglike`). A subset K of a ring's samples (the sampler's pruned likelihood)
is handled exactly by conditioning on the others P, whose residuals r_P are fixed
(the model is ~0 there): ln p(r) = ln p(r_P) + ln N(r_K - mu_K|P, C_K|P) with
mu_K|P = C_KP C_PP^-1 r_P and C_K|P = C_KK - C_KP C_PP^-1 C_PK; the first term is a
constant.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import solve_triangular
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg import solve_triangular as solve_triangular_np

from beaminfer.errors import BeamInferError
from beaminfer.instrument.noise_psd import (
    LIKELIHOOD_PER_DECADE,
    PER_DECADE,
    noise_covariance,
    ou_rates,
    ou_variances,
    refit_variances,
)
from beaminfer.runtime import single_threaded_blas

#: the likelihood's noise models (``--noise``)
NOISE_MODELS = ("white", "correlated")

__all__ = [
    "NOISE_MODELS",
    "NoiseSpec",
    "noise_spec",
    "choose_noise",
    "ring_whiteners",
    "block_whiten",
    "block_loglike",
    "ou_rates",
    "ring_covariance",
    "cholesky",
    "whiten",
    "log_det",
    "gaussian_loglike",
    "offset_marginal_loglike",
    "series_kernel",
    "series_factor",
    "series_components",
    "series_whiten",
    "series_loglike_terms",
    "series_draws",
]


def ring_covariance(
    t_s,
    sigma_mk,
    f_knee_hz,
    slope,
    *,
    lam,
    sample_rate_hz: float,
    n_circles: int,
    period_s: float,
):
    """The noise covariance (mK^2) of one ring's samples at in-circle times ``t_s``.

    Parameters
    ----------
    t_s : array, shape (n,)
        The samples' times within one circle (s): phase / (2 pi) T, or any common
        offset of that; every-circle mode (N = 1) takes any sample times.
    sigma_mk : float or array
        White rms per output sample (mK).
    f_knee_hz, slope : float or array
        Knee frequency (Hz) and slope of the raw 1/f PSD; f_knee = 0 gives white noise.
    lam : array
        OU rates (1/s), :func:`ou_rates` (static).
    sample_rate_hz : float
        Raw sample rate f_s (Hz).
    n_circles : int
        N, circles averaged per sample (1 in every-circle mode).
    period_s : float
        T, the spin period (s).

    Returns
    -------
    jax.Array, shape (n, n)
        C = sigma^2 I + sum_j v_j K_j(t_a - t_b).
    """
    t = jnp.asarray(t_s)
    sigma_raw = sigma_mk * math.sqrt(n_circles)
    v = ou_variances(lam, sigma_raw, sample_rate_hz, f_knee_hz, slope, xp=jnp)
    d = t[:, None] - t[None, :]
    return noise_covariance(d, lam, v, sigma_mk**2, n_circles, period_s, xp=jnp)


def cholesky(cov):
    """Lower Cholesky factor L of a covariance (C = L L^T).

    Parameters
    ----------
    cov : array, shape (n, n)
        Symmetric positive definite.

    Returns
    -------
    jax.Array, shape (n, n)
        L, lower triangular.
    """
    return jnp.linalg.cholesky(cov)


def whiten(chol, resid):
    """Whitened residuals L^-1 r (unit variance, uncorrelated under the model).

    Parameters
    ----------
    chol : array, shape (n, n)
        Lower Cholesky factor of the noise covariance.
    resid : array, shape (n,) or (n, k)
        Residuals (data minus model).

    Returns
    -------
    jax.Array
        L^-1 r; its sum of squares is the chi2 with the correlated noise.
    """
    return solve_triangular(chol, resid, lower=True)


def log_det(chol):
    """ln det C = 2 sum_i ln L_ii.

    Parameters
    ----------
    chol : array, shape (n, n)
        Lower Cholesky factor.

    Returns
    -------
    jax.Array
        The log-determinant of C = L L^T.
    """
    return 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol)))


def gaussian_loglike(resid, chol):
    """ln N(r | 0, L L^T) = -1/2 |L^-1 r|^2 - sum ln L_ii - n/2 ln 2 pi.

    Parameters
    ----------
    resid : array, shape (n,)
        Residuals.
    chol : array, shape (n, n)
        Lower Cholesky factor of the noise covariance.

    Returns
    -------
    jax.Array
        The log-likelihood (scalar).
    """
    w = whiten(chol, resid)
    n = resid.shape[-1]
    return -0.5 * jnp.sum(w * w) - 0.5 * log_det(chol) - 0.5 * n * math.log(2.0 * math.pi)


def offset_marginal_loglike(resid, chol, offset_var):
    """Log-likelihood with a per-ring offset b ~ N(0, s^2) marginalised (module docstring).

    Parameters
    ----------
    resid : array, shape (n,)
        Residuals of one ring.
    chol : array, shape (n, n)
        Lower Cholesky factor of the ring's noise covariance C (without the offset).
    offset_var : float or array
        s^2 (mK^2), the prior variance of the offset.

    Returns
    -------
    jax.Array
        ln N(r | 0, C + s^2 1 1^T), by Sherman-Morrison (no n x n matrix formed).
    """
    n = resid.shape[-1]
    w = whiten(chol, resid)
    u = whiten(chol, jnp.ones(n))
    uu, uw = jnp.sum(u * u), jnp.sum(u * w)
    den = 1.0 + offset_var * uu
    quad = jnp.sum(w * w) - offset_var * uw**2 / den
    ldet = log_det(chol) + jnp.log(den)
    return -0.5 * quad - 0.5 * ldet - 0.5 * n * math.log(2.0 * math.pi)


@dataclass(frozen=True)
class NoiseSpec:
    """The fixed noise parameters of one transit's correlated likelihood.

    Parameters
    ----------
    sigma_mk : float
        White rms per output sample (mK).
    f_knee_hz, slope : float
        Knee frequency (Hz; 0: white) and slope of the raw 1/f PSD.
    sample_rate_hz : float
        Raw sample rate f_s (Hz).
    f_min_hz : float
        Lowest frequency of the OU grid (Hz), as the simulator's.
    n_circles : int
        Circles averaged per sample (N; 1 in every-circle mode).
    period_s : float
        Spin period T (s).
    sampling : {"ring", "circle"}
        The TOD's sampling mode.
    source : str
        Where the values come from (``tod`` or the estimate file's path).
    """

    sigma_mk: float
    f_knee_hz: float
    slope: float
    sample_rate_hz: float
    f_min_hz: float
    n_circles: int
    period_s: float
    sampling: str
    source: str = "tod"

    @property
    def rates(self) -> np.ndarray:
        """The OU rates lambda_j (1/s) of :func:`ou_rates`."""
        return ou_rates(self.sample_rate_hz, self.f_min_hz)

    @property
    def variances(self) -> np.ndarray:
        """The OU variances v_j (mK^2) of the raw process (sigma_raw = sigma sqrt(N))."""
        sigma_raw = self.sigma_mk * math.sqrt(self.n_circles)
        lam = self.rates
        return ou_variances(lam, sigma_raw, self.sample_rate_hz, self.f_knee_hz, self.slope)

    def record(self) -> dict:
        """The fields, JSON-able."""
        return asdict(self)


def _attr(attrs, key, default=None):
    if key in attrs and str(attrs[key]) != "":
        return float(attrs[key])
    if default is None:
        raise BeamInferError(f"the TOD has no {key!r} attribute, which the correlated noise needs")
    return float(default)


def noise_spec(attrs, time_s=None, estimate: dict | None = None, source: str = "tod") -> NoiseSpec:
    """The noise parameters of a transit: its TOD attributes, or a noise estimate.

    Parameters
    ----------
    attrs : dict
        The TOD's attributes (``noise_sigma_mk``, ``f_knee_hz``, ``noise_slope``,
        ``sample_rate_hz``, ``sampling``, ``spin_period_s``, ``noise_circles_averaged``,
        ``noise_f_min_hz``).
    time_s : array, optional
        The sample times, for f_min = 1 / span when the TOD records none.
    estimate : dict, optional
        A ``beaminfer noise`` file's content: its ``estimate`` (sigma_mk, f_knee_hz,
        slope, or their ``likelihood_*`` versions where it has them: the Welch-Whittle
        fit in the likelihood's convention) and ``selection`` (f_min_hz) replace the
        TOD's values.
    source : str
        Recorded as :attr:`NoiseSpec.source`.

    Returns
    -------
    NoiseSpec
        The parameters.
    """
    sampling = str(attrs.get("sampling", "ring"))
    n_avg = int(attrs.get("noise_circles_averaged", attrs.get("circles_per_ring", 1)))
    n_avg = n_avg if sampling == "ring" else 1
    period = _attr(attrs, "spin_period_s", 60.0 / _attr(attrs, "spin_rate_rpm", 1.0))
    sigma = _attr(attrs, "noise_sigma_mk")
    f_knee = _attr(attrs, "f_knee_hz", 0.0)
    slope = _attr(attrs, "noise_slope", 1.0)
    f_min = None
    if "noise_f_min_hz" in attrs:
        f_min = _attr(attrs, "noise_f_min_hz")
    if estimate is not None:
        est = estimate["estimate"]
        sigma, f_knee, slope = (float(est[k]) for k in ("sigma_mk", "f_knee_hz", "slope"))
        # a Welch-Whittle estimate also gives them in the likelihood's own convention
        lik = [
            float(est.get(f"likelihood_{k}", math.nan)) for k in ("sigma_mk", "f_knee_hz", "slope")
        ]
        if all(math.isfinite(v) for v in lik):
            sigma, f_knee, slope = lik
        f_min = float(estimate.get("selection", {}).get("f_min_hz", f_min or 0.0)) or f_min
    if f_min is None:
        span = float(np.ptp(time_s)) if time_s is not None and len(time_s) else 0.0
        rate = _attr(attrs, "sample_rate_hz", 1.0) if "sample_rate_hz" in attrs else 1.0
        f_min = 1.0 / max(span + (n_avg - 1) * period, 1.0 / rate)
    return NoiseSpec(
        sigma_mk=sigma,
        f_knee_hz=f_knee,
        slope=slope,
        sample_rate_hz=_attr(attrs, "sample_rate_hz", math.nan),
        f_min_hz=float(f_min),
        n_circles=n_avg,
        period_s=period,
        sampling=sampling,
        source=source,
    )


def choose_noise(choice: str | None, specs) -> str:
    """The noise model: ``choice``, or (None / ``"auto"``) correlated where f_knee > 0.

    Parameters
    ----------
    choice : {"white", "correlated", "auto"} or None
        The user's choice.
    specs : sequence of NoiseSpec
        The transits' noise parameters.

    Returns
    -------
    str
        ``"white"`` or ``"correlated"``.
    """
    if choice in (None, "auto"):
        return "correlated" if any(s.f_knee_hz > 0 for s in specs) else "white"
    if choice not in NOISE_MODELS:
        raise BeamInferError(f"noise model must be one of {NOISE_MODELS} or 'auto', got {choice!r}")
    return choice


def ring_block_covariance(spec: NoiseSpec, t_s, offset_sd_mk: float = 0.0) -> np.ndarray:
    """One ring's noise covariance (numpy), plus s^2 1 1^T for a marginalised offset.

    Parameters
    ----------
    spec : NoiseSpec
        The noise parameters.
    t_s : array, shape (n,)
        The ring's sample times (s): their differences are the in-circle time
        differences.
    offset_sd_mk : float
        s, the prior sd of a per-ring baseline offset (0: none).

    Returns
    -------
    numpy.ndarray, shape (n, n)
        C (+ s^2 1 1^T), the covariance of :func:`ring_covariance`.
    """
    t = np.asarray(t_s, dtype=float)
    # the kernel of each distinct |t_a - t_b| once (a ring's samples lie on a phase grid)
    lags, inverse = np.unique(np.abs(t[:, None] - t[None, :]), return_inverse=True)
    c = noise_covariance(
        lags, spec.rates, spec.variances, spec.sigma_mk**2, spec.n_circles, spec.period_s
    )
    return c[inverse.reshape(t.size, t.size)] + offset_sd_mk**2


def ring_whiteners(
    spec: NoiseSpec, time_s, ring, n_rings: int, keep=None, fixed_resid=None, offset_sd_mk=0.0
) -> dict:
    """Each ring's inverse Cholesky factor, padded (numpy, once per noise model).

    Parameters
    ----------
    spec : NoiseSpec
        The noise parameters.
    time_s : array, shape (n,)
        Every sample's time (s).
    ring : array of int, shape (n,)
        Every sample's ring, 0..n_rings-1.
    n_rings : int
        Number of rings.
    keep : array of int, optional
        Positions (into the n samples) of the likelihood's samples; the others are
        conditioned on (module docstring). None: every sample.
    fixed_resid : array, shape (n,), optional
        The residuals of the samples not kept (needed with ``keep``).
    offset_sd_mk : float
        Marginalised per-ring offset's prior sd (0: none), in the covariance.

    Returns
    -------
    dict of numpy arrays
        ``w_index`` (R, m): the kept samples' positions in the likelihood's array (0 at
        a pad), ``w_mask`` (R, m), ``w_inv`` (R, m, m): L^-1 (zero rows and columns at
        pads), ``w_shift`` (R, m): the conditional mean mu_K|P, ``w_half_logdet``
        (R,): sum ln L_ii, ``w_count`` (R,): samples per ring. With ``keep``, the rings
        none of whose samples is kept are left out (R counts the others).
    """
    n = len(ring)
    subset = keep is not None
    keep = np.arange(n) if keep is None else np.asarray(keep)
    pos = np.full(n, -1)
    pos[keep] = np.arange(keep.size)
    kept = np.zeros(n, bool)
    kept[keep] = True
    members = [np.flatnonzero(ring == r) for r in range(n_rings)]
    m = max(1, max(int(kept[idx].sum()) for idx in members))
    out = {
        "w_index": np.zeros((n_rings, m), np.int32),
        "w_mask": np.zeros((n_rings, m)),
        "w_inv": np.zeros((n_rings, m, m)),
        "w_shift": np.zeros((n_rings, m)),
        "w_half_logdet": np.zeros(n_rings),
        "w_count": np.zeros(n_rings),
    }
    with single_threaded_blas():  # many small factorisations
        for r, idx in enumerate(members):
            k_idx, p_idx = idx[kept[idx]], idx[~kept[idx]]
            if k_idx.size == 0:
                continue
            cov = ring_block_covariance(spec, np.asarray(time_s)[idx], offset_sd_mk)
            ki, pi = np.flatnonzero(kept[idx]), np.flatnonzero(~kept[idx])
            c_kk, shift = cov[np.ix_(ki, ki)], np.zeros(ki.size)
            if pi.size:
                c_kp, c_pp = cov[np.ix_(ki, pi)], cov[np.ix_(pi, pi)]
                gain = cho_solve(cho_factor(c_pp, lower=True), c_kp.T).T
                c_kk = c_kk - gain @ c_kp.T
                shift = gain @ np.asarray(fixed_resid)[p_idx]
            chol = np.linalg.cholesky(0.5 * (c_kk + c_kk.T))
            j = k_idx.size
            out["w_index"][r, :j] = pos[k_idx]
            out["w_mask"][r, :j] = 1.0
            out["w_inv"][r, :j, :j] = solve_triangular_np(chol, np.eye(j), lower=True)
            out["w_shift"][r, :j] = shift
            out["w_half_logdet"][r] = np.sum(np.log(np.diag(chol)))
            out["w_count"][r] = j
    if subset:  # a ring with no sample kept adds a constant: left out of the blocks
        rows = np.flatnonzero(out["w_count"] > 0)
        out = {k: v[rows] for k, v in out.items()}
    return out


def _blocked(blocks: dict, resid):
    """Each ring's residuals minus its conditional mean, (R, m), zero at the pads.

    With ``w_index`` the residuals are gathered; without it the likelihood's samples are
    laid out block by block already (:meth:`~beaminfer.infer.models.BeamModel.whiten`
    for the full-rate crossings: pads hold a zero residual), and reshaped.
    """
    if "w_index" in blocks:
        resid = resid[blocks["w_index"]]
    else:
        resid = resid.reshape(blocks["w_mask"].shape)
    return resid * blocks["w_mask"] - blocks["w_shift"]


def block_whiten(blocks: dict, resid):
    """Whitened residuals of every ring, L_r^-1 (r_r - mu_r): one matrix product per ring.

    Parameters
    ----------
    blocks : dict
        :func:`ring_whiteners`'s arrays (numpy or JAX).
    resid : array, shape (n,)
        The residuals of the likelihood's samples.

    Returns
    -------
    jax.Array, shape (R, m)
        Zero at the pads.
    """
    return jnp.einsum("rij,rj->ri", blocks["w_inv"], _blocked(blocks, resid))


@jax.custom_jvp
def _quadratic(prec, d):
    """d_r^T P_r d_r per row (P_r symmetric); its derivative reuses P_r d_r."""
    return jnp.sum(d * jnp.einsum("rij,rj->ri", prec, d), axis=-1)


def _quadratic_jvp(primals, tangents):
    prec, d = primals
    d_prec, d_d = tangents
    pd = jnp.einsum("rij,rj->ri", prec, d)
    out = jnp.sum(d * pd, axis=-1)
    zero = jax.custom_derivatives.SymbolicZero
    tangent = jnp.zeros_like(out)
    if not isinstance(d_d, zero):
        tangent = tangent + 2.0 * jnp.sum(pd * d_d, axis=-1)
    if not isinstance(d_prec, zero):  # (never in the sampler: P is data)
        tangent = tangent + jnp.sum(d * jnp.einsum("rij,rj->ri", d_prec, d), axis=-1)
    return out, tangent


_quadratic.defjvp(_quadratic_jvp, symbolic_zeros=True)


def block_loglike(blocks: dict, resid):
    """Per-ring Gaussian log-likelihood -1/2 |w_r|^2 - sum ln L_ii - n_r/2 ln 2 pi.

    With the precision ``w_prec`` (the full-rate crossings) |w_r|^2 is d_r^T P_r d_r,
    whose gradient 2 P_r d_r reuses the product of the value: one (m x m) product per
    ring per gradient instead of two (L^-1 d, then L^-T w).

    Parameters
    ----------
    blocks : dict
        :func:`ring_whiteners`'s arrays.
    resid : array, shape (n,)
        Residuals.

    Returns
    -------
    jax.Array, shape (R,)
        One log-likelihood per ring (their sum is the block-diagonal likelihood).
    """
    if "w_prec" in blocks:
        quad = _quadratic(blocks["w_prec"], _blocked(blocks, resid))
    else:
        w = block_whiten(blocks, resid)
        quad = jnp.sum(w * w, axis=1)
    return -0.5 * quad - blocks["w_half_logdet"] - 0.5 * blocks["w_count"] * math.log(2.0 * math.pi)


def series_kernel(spec: NoiseSpec, t_sorted, per_decade: int = LIKELIHOOD_PER_DECADE):
    """The every-circle likelihood's kernel: white variance, OU variances and rates.

    The OU grid has ``per_decade`` components per decade, their variances refitted to
    the simulator's 6-per-decade PSD (:func:`beaminfer.instrument.noise_psd.refit_variances`,
    ``per_decade`` = :data:`PER_DECADE`: the
    simulator's own); then the components that correlate no two samples are folded
    into the white part (:func:`beaminfer.infer.quasisep.fold_fast`).

    Parameters
    ----------
    spec : NoiseSpec
        The noise parameters (every-circle mode: N = 1).
    t_sorted : array, shape (n,)
        The samples' times (s), sorted.
    per_decade : int
        Components per decade of the likelihood's grid.

    Returns
    -------
    tuple
        ``(white_var, amps, rates, psd_rel_err)``: psd_rel_err is the largest relative
        error of the 1/f PSD against the simulator's in that band (0 on its own grid).
    """
    from beaminfer.infer import quasisep

    rates, amps, err = spec.rates, spec.variances, 0.0
    if per_decade != PER_DECADE:
        coarse = ou_rates(spec.sample_rate_hz, spec.f_min_hz, per_decade=per_decade)
        amps, err = refit_variances(rates, amps, coarse, spec.f_min_hz, spec.sample_rate_hz)
        rates = coarse
    white, amps, rates = quasisep.fold_fast(t_sorted, spec.sigma_mk**2, amps, rates)
    return white, amps, rates, err


def series_factor(spec: NoiseSpec, time_s, per_decade: int = LIKELIHOOD_PER_DECADE) -> dict:
    """The O(N) factorisation of a raw-rate (every-circle) series' noise, once.

    The samples are taken in time order; :func:`series_kernel` gives the kernel and
    :func:`beaminfer.infer.quasisep.factor` (celerite2's compiled recursion) factors
    it; the factor is held by :func:`beaminfer.infer.quasisep.register`.

    Parameters
    ----------
    spec : NoiseSpec
        The noise parameters (every-circle mode: N = 1).
    time_s : array, shape (n,)
        The samples' times (s).
    per_decade : int
        Components per decade of the likelihood's OU grid.

    Returns
    -------
    dict of arrays
        ``q_order`` (n,): the time order, ``q_d`` (n,): D of the factor in time order,
        ``q_key``: the registry key of the factor (keep this array: the factor lives as
        long as it does).
    """
    from beaminfer.infer import quasisep

    t = np.asarray(time_s, dtype=float)
    order = np.argsort(t, kind="stable")
    white, amps, rates, _ = series_kernel(spec, t[order], per_decade)
    fac = quasisep.factor(t[order], white, amps, rates)
    return {"q_order": order.astype(np.int32), "q_d": fac.d, "q_key": quasisep.register(fac)}


def series_components(factors: dict) -> int:
    """J, the OU components a series factor kept after folding the fastest.

    Parameters
    ----------
    factors : dict
        :func:`series_factor`'s arrays (or a model's arrays holding them).

    Returns
    -------
    int
        The number of components.
    """
    from beaminfer.infer import quasisep

    return quasisep.lookup(factors["q_key"]).n_components


def series_whiten(factors: dict, resid):
    """Whitened residuals of the series (time order), O(N J).

    Parameters
    ----------
    factors : dict
        :func:`series_factor`'s arrays.
    resid : array, shape (n,) or (n, k)
        Residuals in the data's order.

    Returns
    -------
    jax.Array
        z_n / sqrt(D_n) in time order.
    """
    from beaminfer.infer import quasisep

    f = factors
    return quasisep.whiten(f["q_key"], f["q_d"], resid[f["q_order"]])


def series_loglike_terms(factors: dict, resid):
    """Per-sample terms of the series' log-likelihood, in time order, O(N J).

    Parameters
    ----------
    factors : dict
        :func:`series_factor`'s arrays.
    resid : array, shape (n,)
        Residuals in the data's order.

    Returns
    -------
    jax.Array, shape (n,)
        ln p(r_n | r_1 .. r_{n-1}) in time order (their sum: the log-likelihood).
    """
    from beaminfer.infer import quasisep

    f = factors
    return quasisep.loglike_terms(f["q_key"], f["q_d"], resid[f["q_order"]])


def series_draws(factors: dict, rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` draws of the series' noise under its model, L (sqrt(D) xi), data order.

    Parameters
    ----------
    factors : dict
        :func:`series_factor`'s arrays.
    rng : numpy.random.Generator
        The source of xi ~ N(0, I).
    k : int
        Number of draws.

    Returns
    -------
    ndarray, shape (k, n)
        The draws (mK).
    """
    from beaminfer.infer import quasisep

    order = np.asarray(factors["q_order"])
    e = np.sqrt(np.asarray(factors["q_d"]))[:, None] * rng.standard_normal((order.size, k))
    out = np.zeros((k, order.size))
    out[:, order] = quasisep.lookup(factors["q_key"]).apply(e, "matmul_lower").T
    return out
