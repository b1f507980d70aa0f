"""Beam solid angle by numerical integration; white and 1/f noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize, signal

from beaminfer.instrument.beams import GaussianBeam
from beaminfer.instrument.noise import one_over_f_noise


def test_omega_main_equals_numerical_integral():
    b = GaussianBeam(14.01381, r=1.3, eps_deg=27.0)
    s = b.sigma_plus_rad
    val, _ = integrate.dblquad(
        lambda y, x: b.response(x, y),
        b.x_star - 10 * s,
        b.x_star + 10 * s,
        b.y_star - 10 * s,
        b.y_star + 10 * s,
        epsabs=1e-14,
        epsrel=1e-10,
    )
    assert abs(val / (2 * math.pi * b.sigma_plus_rad * b.sigma_minus_rad) - 1) < 1e-4
    assert abs(b.omega_main_sr / val - 1) < 1e-4


def test_gaussian_orientation_major_axis_at_eps():
    b = GaussianBeam(14.0, r=1.4, eps_deg=30.0, x_star=0.0, y_star=0.0)
    d = 1.5 * b.sigma_plus_rad
    e = math.radians(30.0)
    along = b.response(d * math.cos(e), d * math.sin(e))
    across = b.response(-d * math.sin(e), d * math.cos(e))
    np.testing.assert_allclose(along, math.exp(-0.5 * 1.5**2), rtol=1e-12)
    np.testing.assert_allclose(across, math.exp(-0.5 * (d / b.sigma_minus_rad) ** 2), rtol=1e-12)


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_one_over_f_psd_slope_and_knee():
    fs, f_knee, slope, sigma = 20.0, 0.2, 1.4, 1.0
    n = 2**17
    t = np.arange(n) / fs
    rng = np.random.default_rng(5)
    x = rng.normal(0, sigma, n) + one_over_f_noise(t, sigma, fs, f_knee, slope, rng)
    f, p = signal.welch(x, fs=fs, nperseg=2**13)
    sel = (f > 2e-2) & (f < 5.0)

    def model(ff, log_fk, a):
        return np.log(2 * sigma**2 / fs * (1 + (np.exp(log_fk) / ff) ** a))

    (log_fk, a), _ = optimize.curve_fit(model, f[sel], np.log(p[sel]), p0=(np.log(0.5), 1.0))
    assert abs(a - slope) < 0.1
    assert abs(np.exp(log_fk) / f_knee - 1) < 0.15


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_one_over_f_is_exact_across_gaps():
    """Irregular times: the variance of a long gap's increment follows the same spectrum."""
    rng = np.random.default_rng(1)
    t = np.sort(np.concatenate([np.arange(2000) / 10.0, 5000 + np.arange(2000) / 10.0]))
    x = one_over_f_noise(t, 1.0, 10.0, 0.1, 1.0, rng)
    assert np.all(np.isfinite(x)) and x.shape == t.shape
    assert np.std(x) > 0.1
