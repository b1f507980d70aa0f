"""The noise estimate: maximum of the block-composite Gaussian likelihood.

Each block of off-beam samples (:mod:`beaminfer.products.noise.read`) is modelled as
N(mu_b, C(theta)) with C the ring-averaged (ring mode) or raw (every-circle mode)
white + 1/f covariance of :func:`beaminfer.infer.noise_cov.ring_covariance`,
theta = (ln sigma, ln f_knee, slope), sigma the white rms per output sample. The block
mean mu_b is marginalised with a flat prior (the s -> infinity limit of
:func:`beaminfer.infer.noise_cov.offset_marginal_loglike`, a fixed constant dropped:
-1/2 [|w|^2 - (u.w)^2 / |u|^2] - 1/2 [ln det C + ln |u|^2], u = L^-1 1, w = L^-1 y),
so that a sky or baseline offset does not
enter; the blocks are treated as independent (a composite likelihood: the low-frequency
correlation between blocks is left out). Errors: the inverse Hessian of -ln L at the
maximum, in theta, propagated to sigma and f_knee.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.products.noise.read import NoiseBlocks


@dataclass(frozen=True)
class NoiseEstimate:
    """White level, knee and slope with their 1-sd errors."""

    sigma_mk: float  # white rms per output sample
    sigma_err_mk: float
    sigma_raw_mk: float  # white rms per raw-rate sample
    white_psd_mk2_s: float  # P_w = 2 sigma_raw^2 / f_s
    f_knee_hz: float
    f_knee_err_hz: float
    slope: float
    slope_err: float
    n_blocks: int
    n_samples: int
    neg_loglike: float
    converged: bool
    #: "block-composite" (ring / every-circle blocks) or "welch-whittle" (any full-rate TOD)
    method: str = "block-composite"
    #: 2 Delta ln L of the 1/f model over white alone (NaN where not computed)
    delta_chi2_white: float = math.nan
    #: the 1/f part is detected: ``--noise auto`` picks the correlated likelihood
    f_knee_significant: bool = False
    #: the parameters the correlated likelihood takes (NaN: the ones above); the
    #: Welch-Whittle fit gives them in the likelihood's sampled-OU convention
    #: (:mod:`beaminfer.products.noise.whittle`)
    likelihood_sigma_mk: float = math.nan
    likelihood_f_knee_hz: float = math.nan
    likelihood_slope: float = math.nan


def _objective(blocks: NoiseBlocks):
    import jax
    import jax.numpy as jnp

    from beaminfer.infer import noise_cov as nc

    lam = nc.ou_rates(blocks.sample_rate_hz, blocks.f_min_hz)
    data = jnp.asarray(blocks.values_mk.T)  # (m, B)
    m, n_b = data.shape

    def neg(theta):
        sigma, fk, slope = jnp.exp(theta[0]), jnp.exp(theta[1]), theta[2]
        cov = nc.ring_covariance(
            blocks.time_s,
            sigma,
            fk,
            slope,
            lam=lam,
            sample_rate_hz=blocks.sample_rate_hz,
            n_circles=blocks.n_circles,
            period_s=blocks.period_s,
        )
        chol = nc.cholesky(cov)
        w = nc.whiten(chol, data)
        u = nc.whiten(chol, jnp.ones(m))
        uu = jnp.sum(u * u)  # flat-prior limit of the offset marginal (REML)
        quad = jnp.sum(w * w) - jnp.sum((u @ w) ** 2) / uu
        ldet = nc.log_det(chol) + jnp.log(uu)
        return 0.5 * quad + 0.5 * n_b * ldet + 0.5 * (m - 1) * n_b * math.log(2.0 * math.pi)

    return jax.jit(neg), jax.jit(jax.value_and_grad(neg)), jax.jit(jax.hessian(neg))


def estimate_noise(blocks: NoiseBlocks, f_knee0_hz: float = 0.05) -> NoiseEstimate:
    """Fit white level, f_knee and slope to the off-beam blocks.

    Parameters
    ----------
    blocks : NoiseBlocks
        From :func:`beaminfer.products.noise.read.off_beam_blocks`.
    f_knee0_hz : float
        Starting knee frequency.

    Returns
    -------
    NoiseEstimate
        The maximum-likelihood values and inverse-Hessian errors.

    Raises
    ------
    BeamInferError
        When the fit does not find a finite maximum.
    """
    from scipy import optimize

    neg, vg, hess = _objective(blocks)
    d = np.diff(blocks.values_mk, axis=1)
    sigma0 = float(np.std(d) / math.sqrt(2.0))
    x0 = np.array([math.log(sigma0), math.log(f_knee0_hz), 1.0])

    def fun(x):
        v, g = vg(x)
        return float(v), np.asarray(g, dtype=float)

    res = optimize.minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=[(None, None), (math.log(1e-6), math.log(blocks.sample_rate_hz)), (0.05, 1.95)],
    )
    if not np.all(np.isfinite(res.x)) or not np.isfinite(res.fun):
        raise BeamInferError("the noise fit found no finite maximum")
    h = np.asarray(hess(res.x), dtype=float)
    try:
        cov = np.linalg.inv(h)
        err = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        err = np.full(3, np.nan)
    sigma, fk, slope = math.exp(res.x[0]), math.exp(res.x[1]), float(res.x[2])
    sigma_raw = sigma * math.sqrt(blocks.n_circles)
    return NoiseEstimate(
        sigma_mk=sigma,
        sigma_err_mk=sigma * float(err[0]),
        sigma_raw_mk=sigma_raw,
        white_psd_mk2_s=2.0 * sigma_raw**2 / blocks.sample_rate_hz,
        f_knee_hz=fk,
        f_knee_err_hz=fk * float(err[1]),
        slope=slope,
        slope_err=float(err[2]),
        n_blocks=int(blocks.values_mk.shape[0]),
        n_samples=int(blocks.values_mk.size),
        neg_loglike=float(res.fun),
        converged=bool(res.success),
        f_knee_significant=bool(fk > 3.0 * fk * float(err[1])),
    )
