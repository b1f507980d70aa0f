"""Detector noise: white noise and 1/f noise at arbitrary (irregular) sample times.

1/f noise with one-sided PSD P(f) = P_w (f_knee / f)^slope (P_w = 2 sigma^2 / f_s,
the white level) is built as a sum of Ornstein-Uhlenbeck processes with
log-spaced damping rates lambda_j and variances v_j = c lambda_j^(1 - slope)
Delta ln(lambda), whose Lorentzians add up to the power law for
0 < slope < 2 (c = A cos(pi (1 - slope)/2) / (2 pi), A = P_w (2 pi f_knee)^slope).
Each process is updated exactly across any gap, so a transit's arcs, separated
by minutes or hours, carry the right correlations without simulating the
samples in between.
"""

from __future__ import annotations

import math

import numpy as np


def white_sigma_from_net(
    net_uk_sqrt_s: float, sample_time_s: float, n_average: int = 1, n_radiometers: int = 1
) -> float:
    """White-noise rms per sample (mK) from the NET, integration time and averaging."""
    return net_uk_sqrt_s * 1e-3 / math.sqrt(sample_time_s * n_average * n_radiometers)


def ou_components(
    sigma_mk: float,
    sample_rate_hz: float,
    f_knee_hz: float,
    slope: float,
    f_min_hz: float,
    per_decade: int = 6,
):
    """Damping rates (1/s) and variances (mK^2) of the OU processes that make 1/f noise."""
    if not 0.0 < slope < 2.0:
        raise ValueError("1/f slope must lie in (0, 2)")
    p_white = 2.0 * sigma_mk**2 / sample_rate_hz
    amp = p_white * (2.0 * math.pi * f_knee_hz) ** slope
    c = amp * math.cos(math.pi * (1.0 - slope) / 2.0) / (2.0 * math.pi)
    lo = 2.0 * math.pi * f_min_hz / 10.0
    hi = 2.0 * math.pi * sample_rate_hz * 10.0
    n = int(math.ceil(per_decade * math.log10(hi / lo))) + 1
    lam = np.geomspace(lo, hi, n)
    dlog = math.log(lam[1] / lam[0])
    var = c * lam ** (1.0 - slope) * dlog
    return lam, var


def one_over_f_noise(
    time_s,
    sigma_mk: float,
    sample_rate_hz: float,
    f_knee_hz: float,
    slope: float,
    rng: np.random.Generator,
    f_min_hz: float | None = None,
):
    """1/f noise (mK) at sorted sample times (s), exact across gaps; no white part."""
    import jax
    import jax.numpy as jnp

    t = np.asarray(time_s, dtype=float)
    if t.size == 0:
        return np.zeros(0)
    if np.any(np.diff(t) < 0):
        raise ValueError("sample times must be sorted")
    span = max(t[-1] - t[0], 1.0 / sample_rate_hz)
    f_min = f_min_hz if f_min_hz is not None else 1.0 / span
    lam, var = ou_components(sigma_mk, sample_rate_hz, f_knee_hz, slope, f_min)
    dt = np.diff(t, prepend=t[0])

    def combine(left, right):
        a_l, b_l = left
        a_r, b_r = right
        return a_l * a_r, a_r * b_l + b_r

    scan = jax.jit(lambda a, d: jax.lax.associative_scan(combine, (a, d))[1].sum(axis=1))
    out = np.zeros(t.size)
    group = 8  # components per pass, to bound memory at (n, 8) arrays
    for j in range(0, lam.size, group):
        lam_g, var_g = lam[j : j + group], var[j : j + group]
        a = np.exp(-np.outer(dt, lam_g))
        xi = rng.standard_normal(a.shape)
        drive = np.sqrt(var_g * (1.0 - a**2)) * xi
        drive[0] = np.sqrt(var_g) * xi[0]  # start in the stationary state
        out += np.asarray(scan(jnp.asarray(a), jnp.asarray(drive)))
    return out
