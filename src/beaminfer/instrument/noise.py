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

import functools
import math

import numpy as np

from beaminfer.instrument.noise_psd import PER_DECADE, ou_rates, ou_variances


def white_sigma_from_net(
    net_uk_sqrt_s: float, sample_time_s: float, n_average: int = 1, n_radiometers: int = 1
) -> float:
    """White-noise rms per sample (mK) from the NET, integration time and averaging.

    Parameters
    ----------
    net_uk_sqrt_s : float
        Noise-equivalent temperature (uK s^1/2).
    sample_time_s : float
        Integration time of one raw sample (s).
    n_average : int
        Raw samples averaged per output sample (circles per ring in ring mode).
    n_radiometers : int
        Radiometers combined.

    Returns
    -------
    float
        NET 1e-3 / sqrt(t n_average n_radiometers).
    """
    return net_uk_sqrt_s * 1e-3 / math.sqrt(sample_time_s * n_average * n_radiometers)


def ou_components(
    sigma_mk: float,
    sample_rate_hz: float,
    f_knee_hz: float,
    slope: float,
    f_min_hz: float,
    per_decade: int = PER_DECADE,
):
    """Damping rates (1/s) and variances (mK^2) of the OU processes that make 1/f noise.

    ``sigma_mk`` is the white rms per raw sample; see :mod:`beaminfer.instrument.noise_psd`.
    """
    if not 0.0 < slope < 2.0:
        raise ValueError("1/f slope must lie in (0, 2)")
    lam = ou_rates(sample_rate_hz, f_min_hz, per_decade)
    return lam, ou_variances(lam, sigma_mk, sample_rate_hz, f_knee_hz, slope)


def default_f_min_hz(time_s, sample_rate_hz: float) -> float:
    """The lowest frequency the simulator models: 1 / (the span of the raw sample times)."""
    t = np.asarray(time_s, dtype=float)
    return 1.0 / max(float(t[-1] - t[0]), 1.0 / sample_rate_hz)


def ring_averaged_one_over_f(
    first_time_s,
    ring,
    n_circles: int,
    period_s: float,
    sigma_raw_mk: float,
    sample_rate_hz: float,
    f_knee_hz: float,
    slope: float,
    rng: np.random.Generator,
    f_min_hz: float | None = None,
):
    """Ring-averaged 1/f noise (mK): the raw process averaged over the circles of each ring.

    Each output sample of ring r is the mean of the raw 1/f process at the N raw times
    ``first_time_s + c T`` (c = 0 .. N-1): the raw process is simulated exactly (OU
    updates across every gap, :func:`one_over_f_noise`) at the in-patch phases of every
    circle, then averaged. Its covariance within a ring is
    :func:`beaminfer.instrument.noise_psd.ring_kernel`; no white part.

    Parameters
    ----------
    first_time_s : array
        For each output sample, the time (s) of its raw sample on the ring's first
        circle; samples grouped by ring in time order, sorted within each ring, and each
        ring's samples spanning less than one spin period.
    ring : array
        Ring id of each sample.
    n_circles : int
        N, circles per ring.
    period_s : float
        T, the spin period (s).
    sigma_raw_mk : float
        White rms per raw sample (mK): it sets the 1/f amplitude.
    sample_rate_hz, f_knee_hz, slope : float
        Raw sample rate, knee frequency and slope of the raw PSD.
    rng : numpy.random.Generator
        Random numbers.
    f_min_hz : float, optional
        Lowest frequency modelled (default: 1 / the span of the raw times).

    Returns
    -------
    numpy.ndarray
        One value per output sample.
    """
    t0 = np.asarray(first_time_s, dtype=float)
    ring = np.asarray(ring)
    if t0.size == 0:
        return np.zeros(0)
    starts = np.flatnonzero(np.r_[True, ring[1:] != ring[:-1]])
    bounds = np.r_[starts, t0.size]
    offsets = np.arange(n_circles) * period_s
    raw = np.concatenate(
        [
            (offsets[:, None] + t0[a:b][None, :]).ravel()
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]
    )
    if f_min_hz is None:
        f_min_hz = default_f_min_hz(raw, sample_rate_hz)
    x = one_over_f_noise(raw, sigma_raw_mk, sample_rate_hz, f_knee_hz, slope, rng, f_min_hz)
    out = np.empty(t0.size)
    pos = 0
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        k = n_circles * (b - a)
        out[a:b] = x[pos : pos + k].reshape(n_circles, b - a).mean(axis=0)
        pos += k
    return out


#: Rows of one call of the OU scan program: every series is cut into blocks of this many
#: samples (the last one padded), so that one compiled program serves every length.
SCAN_BLOCK = 8192
#: OU components per pass of the scan (the program's columns; a last group is padded)
SCAN_GROUP = 8


@functools.cache
def _ou_scan():
    """The jitted OU recursion x_i = a_i x_{i-1} + d_i over one block of ``SCAN_BLOCK``
    samples and ``SCAN_GROUP`` components (an associative scan), started from the carry
    x_{-1}: (the block's sum over components, its last row). Built once per process and
    of one shape only, so that no series length compiles a program of its own."""
    import jax

    def combine(left, right):
        a_l, b_l = left
        a_r, b_r = right
        return a_l * a_r, a_r * b_l + b_r

    def block(a, d, carry):
        d = d.at[0].add(a[0] * carry)
        x = jax.lax.associative_scan(combine, (a, d))[1]
        return x.sum(axis=1), x[-1]

    return jax.jit(block)


def _scan_blocks(a: np.ndarray, drive: np.ndarray) -> np.ndarray:
    """sum_j x_ij of the OU recursion of (n, k <= SCAN_GROUP) arrays, block after block.

    The padding (rows after the last sample, columns after the last component) has
    a = 1 and d = 0: it adds nothing to the samples and leaves the carry as it is.
    """
    import jax.numpy as jnp

    n, k = a.shape
    scan = _ou_scan()
    carry = jnp.zeros(SCAN_GROUP)
    out = np.empty(n)
    for s in range(0, n, SCAN_BLOCK):
        rows = min(SCAN_BLOCK, n - s)
        a_b, d_b = np.ones((SCAN_BLOCK, SCAN_GROUP)), np.zeros((SCAN_BLOCK, SCAN_GROUP))
        a_b[:rows, :k], d_b[:rows, :k] = a[s : s + rows], drive[s : s + rows]
        x, carry = scan(jnp.asarray(a_b), jnp.asarray(d_b), carry)
        out[s : s + rows] = np.asarray(x)[:rows]
    return out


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
    t = np.asarray(time_s, dtype=float)
    if t.size == 0:
        return np.zeros(0)
    if np.any(np.diff(t) < 0):
        raise ValueError("sample times must be sorted")
    span = max(t[-1] - t[0], 1.0 / sample_rate_hz)
    f_min = f_min_hz if f_min_hz is not None else 1.0 / span
    lam, var = ou_components(sigma_mk, sample_rate_hz, f_knee_hz, slope, f_min)
    dt = np.diff(t, prepend=t[0])

    out = np.zeros(t.size)
    group = SCAN_GROUP  # components per pass, to bound memory at (n, 8) arrays
    for j in range(0, lam.size, group):
        lam_g, var_g = lam[j : j + group], var[j : j + group]
        a = np.exp(-np.outer(dt, lam_g))
        xi = rng.standard_normal(a.shape)
        drive = np.sqrt(var_g * (1.0 - a**2)) * xi
        drive[0] = np.sqrt(var_g) * xi[0]  # start in the stationary state
        out += _scan_blocks(a, drive)
    return out
