"""The 1/f noise PSD as a sum of Ornstein-Uhlenbeck processes, and its ring average.

Raw-rate noise (one sample every 1/f_s) has the one-sided PSD

    P(f) = P_w (1 + (f_knee / f)^slope),  P_w = 2 sigma_raw^2 / f_s,

sigma_raw the white rms per raw sample. Its 1/f part is the sum of OU processes
j with damping rates lambda_j (log-spaced, ``per_decade`` per decade from
2 pi f_min / 10 to 2 pi f_s 10) and variances

    v_j = c lambda_j^(1 - slope) Delta ln lambda,
    c = P_w (2 pi f_knee)^slope cos(pi (1 - slope) / 2) / (2 pi),

whose Lorentzians 4 v_j lambda_j / (lambda_j^2 + (2 pi f)^2) add up to the power law
for 0 < slope < 2. Each OU process has the covariance v_j exp(-lambda_j |tau|).

A ring-mode sample is the average over the N circles (period T) of one pointing
period at one spin phase. Two such samples of one ring, at in-circle times that
differ by Delta (|Delta| < T), have for component j the covariance

    C_j(Delta) = v_j / N^2 sum_{m=-(N-1)}^{N-1} (N - |m|) exp(-lambda_j |m T + Delta|)
               = v_j / N^2 [N e^{-lambda_j |Delta|}
                 + S_N(q_j) (e^{-lambda_j (T - |Delta|)} + e^{-lambda_j (T + |Delta|)})],

    S_N(q) = sum_{m=1}^{N-1} (N - m) q^(m - 1),  q_j = exp(-lambda_j T),

every exponent <= 0 (no overflow for fast components, no cancellation for slow
ones). The white part averages to sigma_raw^2 / N. N = 1 gives the raw process.

The functions take an array namespace ``xp`` (numpy by default, ``jax.numpy``
for the likelihood) so that the simulator and the likelihood share one formula.

The every-circle likelihood's cost grows with the number of components J (O(N J^2)
to factor, O(N J) per pass), and the 1/f power law does not need 6 per decade: a
log-spaced sum of Lorentzians ripples with a relative amplitude ~ 4 exp(-pi^2 /
Delta ln lambda), so :data:`LIKELIHOOD_PER_DECADE` = 2 components per decade, with
their variances refitted by non-negative least squares to the simulator's PSD
(:func:`refit_variances`), match it to 0.5 % over the frequencies the data resolve.
The simulator's draw keeps :data:`PER_DECADE`.
"""

from __future__ import annotations

import math

import numpy as np

#: OU components per decade of damping rate.
PER_DECADE = 6
#: components per decade of the every-circle likelihood's coarser grid (:func:`refit_variances`)
LIKELIHOOD_PER_DECADE = 2


def ou_rates(sample_rate_hz: float, f_min_hz: float, per_decade: int = PER_DECADE) -> np.ndarray:
    """Damping rates lambda_j (1/s) of the OU components, log-spaced.

    Parameters
    ----------
    sample_rate_hz : float
        Raw sample rate f_s (Hz); the grid ends at 2 pi f_s 10.
    f_min_hz : float
        Lowest frequency modelled (Hz), usually 1 / (the span of the data); the grid
        starts at 2 pi f_min / 10.
    per_decade : int
        Components per decade.

    Returns
    -------
    numpy.ndarray
        The rates, ascending.
    """
    lo = 2.0 * math.pi * f_min_hz / 10.0
    hi = 2.0 * math.pi * sample_rate_hz * 10.0
    n = int(math.ceil(per_decade * math.log10(hi / lo))) + 1
    return np.geomspace(lo, hi, n)


def ou_variances(lam, sigma_raw_mk, sample_rate_hz, f_knee_hz, slope, xp=np):
    """Variances v_j (mK^2) of the OU components of the 1/f part.

    Parameters
    ----------
    lam : array
        The rates of :func:`ou_rates` (log-spaced).
    sigma_raw_mk : float or array
        White rms per raw sample (mK).
    sample_rate_hz : float
        Raw sample rate f_s (Hz).
    f_knee_hz, slope : float or array
        Knee frequency (Hz) and slope (0 < slope < 2).
    xp : module
        ``numpy`` or ``jax.numpy``.

    Returns
    -------
    array
        v_j = c lambda_j^(1 - slope) Delta ln lambda (module docstring).
    """
    lam = xp.asarray(lam)
    p_white = 2.0 * sigma_raw_mk**2 / sample_rate_hz
    amp = p_white * (2.0 * math.pi * f_knee_hz) ** slope
    c = amp * xp.cos(math.pi * (1.0 - slope) / 2.0) / (2.0 * math.pi)
    dlog = xp.log(lam[1] / lam[0])
    return c * lam ** (1.0 - slope) * dlog


def circle_sum(lam, n_circles: int, period_s: float, xp=np):
    """S_N(q) = sum_{m=1}^{N-1} (N - m) q^(m - 1), q = exp(-lambda T), per rate.

    Parameters
    ----------
    lam : array
        Rates (1/s).
    n_circles : int
        N, circles averaged.
    period_s : float
        T, the spin period (s).
    xp : module
        ``numpy`` or ``jax.numpy``.

    Returns
    -------
    array
        S_N for each rate (0 when N = 1).
    """
    lam = xp.asarray(lam)
    if n_circles <= 1:
        return xp.zeros_like(lam)
    m = np.arange(1, n_circles, dtype=float)
    terms = (n_circles - m)[:, None] * xp.exp(-(m - 1.0)[:, None] * lam[None, :] * period_s)
    return xp.sum(terms, axis=0)


def ring_kernel(delta_s, lam, n_circles: int, period_s: float, xp=np):
    """Per-component ring-averaged correlation C_j(Delta) / v_j (module docstring).

    Parameters
    ----------
    delta_s : array
        In-circle time differences Delta (s), |Delta| < T when N > 1 (any value when
        N = 1).
    lam : array
        Rates (1/s), shape (J,).
    n_circles : int
        N, circles averaged (1: the raw process).
    period_s : float
        T, the spin period (s).
    xp : module
        ``numpy`` or ``jax.numpy``.

    Returns
    -------
    array
        Shape ``delta_s.shape + (J,)``.
    """
    lam = xp.asarray(lam)
    d = xp.abs(xp.asarray(delta_s))[..., None]
    out = xp.exp(-lam * d) / n_circles
    if n_circles > 1:
        s = circle_sum(lam, n_circles, period_s, xp=xp)
        out = out + s / n_circles**2 * (
            xp.exp(-lam * (period_s - d)) + xp.exp(-lam * (period_s + d))
        )
    return out


def noise_covariance(delta_s, lam, v, white_var_mk2, n_circles: int, period_s: float, xp=np):
    """Noise covariance (mK^2) of samples with pairwise time differences ``delta_s``.

    Parameters
    ----------
    delta_s : array
        Pairwise in-circle time differences (s), e.g. ``t[:, None] - t[None, :]``.
    lam, v : array
        OU rates and variances (:func:`ou_rates`, :func:`ou_variances`).
    white_var_mk2 : float or array
        White variance per output sample (sigma_raw^2 / N), added where Delta = 0.
    n_circles : int
        N, circles averaged per sample (1 in every-circle mode).
    period_s : float
        T, the spin period (s).
    xp : module
        ``numpy`` or ``jax.numpy``.

    Returns
    -------
    array
        sum_j v_j C_j(Delta) / v_j + white_var [Delta == 0].
    """
    delta_s = xp.asarray(delta_s)
    k = ring_kernel(delta_s, lam, n_circles, period_s, xp=xp) @ v
    return k + white_var_mk2 * (delta_s == 0)


def lorentzian_psd(lam, f_hz, xp=np):
    """One-sided PSD of unit-variance OU processes, 4 lambda / (lambda^2 + (2 pi f)^2).

    Parameters
    ----------
    lam : array, shape (J,)
        Rates (1/s).
    f_hz : array, shape (F,)
        Frequencies (Hz).
    xp : module
        ``numpy`` or ``jax.numpy``.

    Returns
    -------
    array, shape (F, J)
        The PSD (1/Hz) of each component at each frequency.
    """
    lam = xp.asarray(lam)[None, :]
    w = 2.0 * math.pi * xp.asarray(f_hz)[:, None]
    return 4.0 * lam / (lam**2 + w**2)


def refit_variances(lam_fine, v_fine, lam_coarse, f_lo_hz, sample_rate_hz, n_freq: int = 4000):
    """Variances on a coarser rate grid whose PSD best matches the fine grid's.

    Non-negative least squares of the relative difference at ``n_freq`` log-spaced
    frequencies from f_lo / 30 to 100 f_s: the band below f_lo pins the slowest
    components, and the band far above the Nyquist frequency pins the fastest, whose
    power the sampled data see aliased (the variance at lag 0 is the integral of the
    PSD: fitted up to f_s / 2 only, it came out 0.9 % of sigma^2 off, which moved
    chi2/DOF by 0.009). Non-negative variances keep the covariance positive definite.

    Parameters
    ----------
    lam_fine, v_fine : array
        The fine grid's rates (1/s) and variances (the simulator's,
        :func:`ou_rates` and :func:`ou_variances`).
    lam_coarse : array
        The coarse grid's rates (1/s).
    f_lo_hz : float
        The lowest frequency the data resolve (1 / span), Hz.
    sample_rate_hz : float
        The raw sample rate f_s (Hz).
    n_freq : int
        Frequencies fitted.

    Returns
    -------
    tuple
        ``(v_coarse, max_rel_err)``: the variances and the largest relative PSD error
        of the 1/f part between f_lo and the Nyquist frequency f_s / 2.
    """
    from scipy.optimize import nnls

    f = np.geomspace(f_lo_hz / 30.0, 100.0 * sample_rate_hz, n_freq)
    target = lorentzian_psd(lam_fine, f) @ np.asarray(v_fine, dtype=float)
    design = lorentzian_psd(lam_coarse, f) / target[:, None]
    v_coarse, _ = nnls(design, np.ones(f.size), maxiter=50 * design.shape[1])
    band = (f >= f_lo_hz) & (f <= 0.5 * sample_rate_hz)
    err = float(np.max(np.abs(design[band] @ v_coarse - 1.0)))
    return v_coarse, err
