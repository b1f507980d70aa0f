"""The Whittle fit of white level, f_knee and slope to a Welch periodogram.

With the mean periodogram Ibar_k of M chunks at the bins f_k
(:mod:`beaminfer.products.noise.welch`), each chunk's I_k ~ P(f_k) Exp(1) independent
over k and chunks (Whittle), so

    -ln L(theta) = M sum_k [ln P(f_k) + Ibar_k / P(f_k)],
    P(f) = P_w (1 + (f_knee / f)^slope),   P_w = 2 sigma^2 / f_s,

theta = (ln P_w, ln f_knee, slope). It is minimised by L-BFGS-B (analytic gradient).
The errors are the inverse of the expected (Fisher) information
M sum_k g_k g_k^T, g_k = d ln P(f_k) / d theta, times the Hann taper's variance
inflation L sum w^4 / (sum w^2)^2 (about 1.94: the tapered bins are correlated, so the
independent-bin information overstates the data's by that factor).

The white-only model (f_knee = 0) is fitted too: ``delta_chi2_white`` = 2 [ln L(theta)
- ln L(white)] (the taper factor divided out), and f_knee counts as detected
(``f_knee_significant``) when it exceeds :data:`DETECTION_CHI2` (chi2 with 2 degrees of
freedom at p = 1e-3): ``--noise auto`` then picks the correlated likelihood.
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.products.noise.compute import NoiseEstimate
from beaminfer.products.noise.welch import WelchSpectrum

#: 2 Delta ln L above which the 1/f part is detected (chi2, 2 dof, p = 1e-3)
DETECTION_CHI2 = 13.8
#: the slope's bounds (the sum-of-OU model covers 0 < slope < 2)
SLOPE_BOUNDS = (0.05, 1.95)


def _model(theta, f):
    ln_pw, ln_fk, slope = theta
    ratio = np.exp(slope * (ln_fk - np.log(f)))
    p = np.exp(ln_pw) * (1.0 + ratio)
    # d ln P / d theta
    frac = ratio / (1.0 + ratio)
    grads = np.stack([np.ones_like(f), slope * frac, frac * (ln_fk - np.log(f))])
    return p, grads


def _neg(theta, spec: WelchSpectrum):
    p, g = _model(theta, spec.freq_hz)
    q = spec.power_mk2_s / p
    m = spec.n_chunks
    value = m * float(np.sum(np.log(p) + q))
    grad = m * (g @ (1.0 - q))
    return value, grad


def whittle_fit(spec: WelchSpectrum, f_knee0_hz: float | None = None) -> NoiseEstimate:
    """Fit P(f) = P_w (1 + (f_knee/f)^slope) to a Welch periodogram (module docstring).

    Parameters
    ----------
    spec : WelchSpectrum
        The averaged periodogram.
    f_knee0_hz : float, optional
        Starting knee; default the geometric mean of the bins' range.

    Returns
    -------
    NoiseEstimate
        sigma (per raw sample), f_knee, slope with 1-sd errors, ``method`` "welch-whittle".

    Raises
    ------
    BeamInferError
        When the fit finds no finite maximum.
    """
    from scipy import optimize

    f = spec.freq_hz
    if f.size < 4:
        raise BeamInferError("fewer than 4 periodogram bins: the off-beam runs are too short")
    top = spec.power_mk2_s[f > 0.5 * f[-1]]
    pw0 = float(np.mean(top)) if top.size else float(np.mean(spec.power_mk2_s))
    fk0 = float(f_knee0_hz) if f_knee0_hz else math.sqrt(f[0] * f[-1])
    lo_fk, hi_fk = math.log(f[0] * 1e-3), math.log(f[-1] * 10.0)
    x0 = np.array([math.log(pw0), min(max(math.log(fk0), lo_fk), hi_fk), 1.0])
    bounds = [(None, None), (lo_fk, hi_fk), SLOPE_BOUNDS]
    best = None
    for start_slope in (1.0, 0.5, 1.5):  # a few starts: the knee-slope valley is long
        x0[2] = start_slope
        res = optimize.minimize(_neg, x0, args=(spec,), jac=True, method="L-BFGS-B", bounds=bounds)
        if best is None or res.fun < best.fun:
            best = res
    if not np.all(np.isfinite(best.x)) or not np.isfinite(best.fun):
        raise BeamInferError("the Whittle noise fit found no finite maximum")
    pw_white = float(np.mean(spec.power_mk2_s))  # the white-only maximum: P_w = mean(Ibar)
    m = spec.n_chunks
    white_neg = m * float(np.sum(np.log(pw_white) + spec.power_mk2_s / pw_white))
    delta = 2.0 * (white_neg - best.fun) / spec.taper_dof_factor
    _, g = _model(best.x, f)
    fisher = m * (g @ g.T) / spec.taper_dof_factor
    try:
        err = np.sqrt(np.clip(np.diag(np.linalg.inv(fisher)), 0.0, None))
    except np.linalg.LinAlgError:
        err = np.full(3, np.nan)
    pw, fk, slope = math.exp(best.x[0]), math.exp(best.x[1]), float(best.x[2])
    sigma = math.sqrt(pw * spec.sample_rate_hz / 2.0)
    return NoiseEstimate(
        sigma_mk=sigma,
        sigma_err_mk=0.5 * sigma * float(err[0]),
        sigma_raw_mk=sigma,
        white_psd_mk2_s=pw,
        f_knee_hz=fk,
        f_knee_err_hz=fk * float(err[1]),
        slope=slope,
        slope_err=float(err[2]),
        n_blocks=m,
        n_samples=spec.n_samples,
        neg_loglike=float(best.fun),
        converged=bool(best.success),
        method="welch-whittle",
        delta_chi2_white=float(delta),
        f_knee_significant=bool(delta > DETECTION_CHI2),
    )
