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
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax.scipy.linalg import solve_triangular

from beaminfer.instrument.noise_psd import noise_covariance, ou_rates, ou_variances

__all__ = [
    "ou_rates",
    "ring_covariance",
    "cholesky",
    "whiten",
    "log_det",
    "gaussian_loglike",
    "offset_marginal_loglike",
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
