"""The Whittle fit of white level, f_knee and slope to a Welch periodogram.

With the mean periodogram Ibar_k of M chunks at the bins f_k
(:mod:`beaminfer.products.noise.welch`), each chunk's I_k ~ P(f_k) Exp(1) independent
over k and chunks (Whittle), so

    -ln L(theta) = M sum_k [ln P(f_k) + Ibar_k / P(f_k)],

theta = (ln P_w, ln f_knee, slope), P_w = 2 sigma^2 / f_s, with two models of P:

- the reported one, the data's discrete-time PSD on [0, f_s / 2] (the convention of
  litebird_sim's and most other noise generators, and of an instrument's spec):

      P(f) = P_w (1 + (f_knee / f)^slope);

- the likelihood's (``likelihood_*`` fields), the PSD of the *sampled* process that the
  correlated likelihood assumes (:mod:`beaminfer.infer.noise_cov`): white plus the sum
  of OU components of :func:`beaminfer.instrument.noise_psd.ou_variances`, whose
  continuous PSD is P_w (f_knee / f)^slope up to 10 f_s. An OU component of variance v
  and rate lambda sampled at dt = 1/f_s has the autocovariance v a^|k|,
  a = e^{-lambda dt}, hence the one-sided discrete PSD

      2 v dt (1 - a^2) / (1 - 2 a cos(2 pi f dt) + a^2)

  (its continuous PSD folded about the Nyquist frequency), so
  P(f) = P_w (1 + f_knee^slope D_slope(f)), D_slope(f) ~ f^-slope well below f_s / 2.
  The 1/f power above the Nyquist frequency, which the OU sum holds, lands in the
  periodogram's flat part: fitting this model, the likelihood's white level does not
  count it twice (for f_knee 1 Hz at 32.5 Hz that is 13 % of the variance).

Each is minimised by L-BFGS-B (gradient by central differences). The errors are the
inverse of the expected (Fisher) information M sum_k g_k g_k^T,
g_k = d ln P(f_k) / d theta, times the Hann taper's variance inflation
L sum w^4 / (sum w^2)^2 (about 1.94: the tapered bins are correlated, so the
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
from beaminfer.instrument.noise_psd import ou_rates, ou_variances
from beaminfer.products.noise.compute import NoiseEstimate
from beaminfer.products.noise.welch import WelchSpectrum

#: 2 Delta ln L above which the 1/f part is detected (chi2, 2 dof, p = 1e-3)
DETECTION_CHI2 = 13.8
#: the slope's bounds (the sum-of-OU model covers 0 < slope < 2)
SLOPE_BOUNDS = (0.05, 1.95)


def ou_shape(f_hz, slope, sample_rate_hz, f_min_hz) -> np.ndarray:
    """D_slope(f): the sampled sum-of-OU 1/f PSD for P_w = 1, f_knee = 1 Hz (docstring).

    Parameters
    ----------
    f_hz : ndarray
        Frequencies (Hz), 0 < f <= f_s / 2.
    slope : float
        The 1/f slope.
    sample_rate_hz, f_min_hz : float
        f_s and the lowest frequency of the OU grid
        (:func:`~beaminfer.instrument.noise_psd.ou_rates`).

    Returns
    -------
    ndarray
        D_slope at ``f_hz``.
    """
    lam = ou_rates(sample_rate_hz, f_min_hz)
    dt = 1.0 / sample_rate_hz
    v = ou_variances(lam, math.sqrt(sample_rate_hz / 2.0), sample_rate_hz, 1.0, slope)
    a = np.exp(-lam * dt)[None, :]
    c = np.cos(2.0 * math.pi * np.asarray(f_hz) * dt)[:, None]
    return (2.0 * dt * (1.0 - a * a) / (1.0 - 2.0 * a * c + a * a)) @ v


def _ln_discrete(theta, spec: WelchSpectrum):
    ln_pw, ln_fk, slope = theta
    return ln_pw + np.log1p(np.exp(slope * (ln_fk - np.log(spec.freq_hz))))


def _ln_sampled(theta, spec: WelchSpectrum):
    ln_pw, ln_fk, slope = theta
    shape = ou_shape(spec.freq_hz, slope, spec.sample_rate_hz, spec.f_min_hz)
    return ln_pw + np.log1p(np.exp(slope * ln_fk) * shape)


def _model(theta, spec: WelchSpectrum, ln_model, step: float = 1e-5):
    """P at the bins and g = d ln P / d theta (3, K), by central differences."""
    theta = np.asarray(theta, dtype=float)
    grads = []
    for i in range(3):
        d = np.zeros(3)
        d[i] = step
        grads.append((ln_model(theta + d, spec) - ln_model(theta - d, spec)) / (2 * step))
    return np.exp(ln_model(theta, spec)), np.array(grads)


def _neg(theta, spec: WelchSpectrum, ln_model):
    p, g = _model(theta, spec, ln_model)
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
    f = spec.freq_hz
    if f.size < 4:
        raise BeamInferError("fewer than 4 periodogram bins: the off-beam runs are too short")
    (pw, fk, slope), err, neg, ok = _fit(spec, _ln_discrete, f_knee0_hz)
    (pw_l, fk_l, slope_l), _, _, _ = _fit(spec, _ln_sampled, fk)
    pw_white = float(np.mean(spec.power_mk2_s))  # the white-only maximum: P_w = mean(Ibar)
    m = spec.n_chunks
    white_neg = m * float(np.sum(np.log(pw_white) + spec.power_mk2_s / pw_white))
    delta = 2.0 * (white_neg - neg) / spec.taper_dof_factor
    sigma = math.sqrt(pw * spec.sample_rate_hz / 2.0)
    sigma_l = math.sqrt(pw_l * spec.sample_rate_hz / 2.0)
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
        neg_loglike=float(neg),
        converged=ok,
        method="welch-whittle",
        delta_chi2_white=float(delta),
        f_knee_significant=bool(delta > DETECTION_CHI2),
        likelihood_sigma_mk=sigma_l,
        likelihood_f_knee_hz=fk_l,
        likelihood_slope=slope_l,
    )


def _fit(spec: WelchSpectrum, ln_model, f_knee0_hz=None):
    """((P_w, f_knee, slope), their errors in (ln P_w, ln f_knee, slope), -ln L, converged)."""
    from scipy import optimize

    f = spec.freq_hz
    top = spec.power_mk2_s[f > 0.5 * f[-1]]
    pw0 = float(np.mean(top)) if top.size else float(np.mean(spec.power_mk2_s))
    fk0 = float(f_knee0_hz) if f_knee0_hz else math.sqrt(f[0] * f[-1])
    lo_fk, hi_fk = math.log(f[0] * 1e-3), math.log(f[-1] * 10.0)
    x0 = np.array([math.log(pw0), min(max(math.log(fk0), lo_fk), hi_fk), 1.0])
    bounds = [(None, None), (lo_fk, hi_fk), SLOPE_BOUNDS]
    best = None
    for start_slope in (1.0, 0.5, 1.5):  # a few starts: the knee-slope valley is long
        x0[2] = start_slope
        res = optimize.minimize(
            _neg, x0, args=(spec, ln_model), jac=True, method="L-BFGS-B", bounds=bounds
        )
        if best is None or res.fun < best.fun:
            best = res
    if not np.all(np.isfinite(best.x)) or not np.isfinite(best.fun):
        raise BeamInferError("the Whittle noise fit found no finite maximum")
    _, g = _model(best.x, spec, ln_model)
    fisher = spec.n_chunks * (g @ g.T) / spec.taper_dof_factor
    try:
        err = np.sqrt(np.clip(np.diag(np.linalg.inv(fisher)), 0.0, None))
    except np.linalg.LinAlgError:
        err = np.full(3, np.nan)
    values = (math.exp(best.x[0]), math.exp(best.x[1]), float(best.x[2]))
    return values, err, float(best.fun), bool(best.success)
