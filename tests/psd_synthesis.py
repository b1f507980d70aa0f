"""An independent continuous-scan transit with 1/f noise, for the full-rate noise tests.

Neither beaminfer's simulator nor its noise generator is used. The noise is a documented
spectral synthesis: for a stationary sequence of M samples at rate f_s with one-sided
PSD P(f), draw white xi ~ N(0, 1) (M samples), take its real FFT Xi_k (E|Xi_k|^2 = M) and

    x = irfft(Xi_k sqrt(P(f_k) f_s / 2)),   f_k = k f_s / M,

whose periodogram 2 |X_k|^2 / (f_s M) has the expectation P(f_k) (P(0) := 0: no mean).
M is twice the TOD's length and the first half is kept, so that the FFT's circular
wrap does not correlate the two ends. P(f) = P_w (1 + (f_knee/f)^slope),
P_w = 2 sigma^2 / f_s.

The scan: the boresight spins at one circle per ``period_s``; each circle the planet
passes the beam along x (the along-scan coordinate x = 2 sin(dphi / 2) sin(theta),
dphi the spin phase from the crossing), and the cross-scan y steps by ``step_arcmin``
per circle. The signal is an elliptical Gaussian beam in closed form,
J = exp(-(u1^2 / (sigma^2 r) + u2^2 r / sigma^2) / 2), times r_k.
"""

from __future__ import annotations

import math

import numpy as np

ARCMIN = math.pi / 180.0 / 60.0

TRUTH = {
    "sigma_arcmin": 14.0,
    "r": 1.15,
    "r_k_mk": 60.0,
    "x_star": 0.0,
    "y_star": 0.0,
}


def one_over_f_noise(rng, n, rate_hz, sigma_mk, f_knee_hz, slope):
    """n samples of white + 1/f noise by spectral synthesis (module docstring)."""
    m = 2 * n
    xi = np.fft.rfft(rng.standard_normal(m))
    f = np.fft.rfftfreq(m, 1.0 / rate_hz)
    p = np.zeros_like(f)
    p[1:] = 2.0 * sigma_mk**2 / rate_hz * (1.0 + (f_knee_hz / f[1:]) ** slope)
    return np.fft.irfft(xi * np.sqrt(p * rate_hz / 2.0), m)[:n]


def continuous_transit(
    seed,
    *,
    f_knee_hz=0.1,
    slope=1.0,
    sigma_mk=2.0,
    rate_hz=32.5,
    period_s=60.0,
    n_circles=44,
    step_arcmin=6.0,
    sin_theta=0.95,
    record_knee=True,
    truth=TRUTH,
):
    """The TOD Dataset of one continuous-scan transit (module docstring)."""
    import xarray as xr

    rng = np.random.default_rng(seed)
    n = int(round(n_circles * period_s * rate_hz))
    t = np.arange(n) / rate_hz
    phase = 2.0 * np.pi * t / period_s
    circle = np.floor(t / period_s).astype(np.int64)
    dphi = np.angle(np.exp(1j * (phase - np.pi)))  # the crossing at phase pi
    x = 2.0 * np.sin(dphi / 2.0) * sin_theta  # one crossing per circle
    y = (circle - (n_circles - 1) / 2.0 + rng.uniform(-0.5, 0.5)) * step_arcmin * ARCMIN
    y = y + 0.3 * ARCMIN * np.sin(2 * np.pi * t / (n_circles * period_s))  # a slow drift
    s = truth["sigma_arcmin"] * ARCMIN
    u1, u2 = x - truth["x_star"], y - truth["y_star"]
    signal = truth["r_k_mk"] * np.exp(
        -0.5 * (u1**2 / (s**2 * truth["r"]) + u2**2 * truth["r"] / s**2)
    )
    noise = one_over_f_noise(rng, n, rate_hz, sigma_mk, f_knee_hz, slope)
    mean_d = 6.3e8
    data = {
        "time_s": ("sample", t),
        "ring": ("sample", circle),
        "circle": ("sample", np.zeros(n, np.int32)),
        "x_t": ("sample", x),
        "y_t": ("sample", y),
        "distance_km": ("sample", np.full(n, mean_d)),
        "total_mk": ("sample", signal + noise),
        "signal_mk": ("sample", signal),
        "flags": ("sample", np.zeros(n, np.uint8)),
    }
    ds = xr.Dataset(data)
    ds.attrs = {
        "format": "beaminfer-transit-tod",
        "format_version": 1,
        "planet": "jupiter",
        "event": "Jupiter (independent continuous scan)",
        "sampling": "imported",
        "sample_rate_hz": rate_hz,
        "noise_sigma_mk": sigma_mk,
        "mean_distance_km": mean_d,
        "x_star_nominal": 0.0,
        "y_star_nominal": 0.0,
        "patch_half_width_deg": 90.0,
        "true_sigma_arcmin": truth["sigma_arcmin"],
        "true_r": truth["r"],
        "true_eps_deg": 0.0,
        "true_x_star": truth["x_star"],
        "true_y_star": truth["y_star"],
        "true_r_k_mk": truth["r_k_mk"],
        "synthesis_seed": int(seed),
        "synthesis_f_knee_hz": f_knee_hz,
        "synthesis_slope": slope,
    }
    if record_knee:
        ds.attrs.update({"f_knee_hz": f_knee_hz, "noise_slope": slope})
    return ds
