"""Ring-averaged 1/f noise: the closed-form covariance, Monte Carlo, and the simulator."""

from __future__ import annotations

import math

import numpy as np
from helpers import MODELS

from beaminfer.instrument.noise import ring_averaged_one_over_f
from beaminfer.instrument.noise_psd import noise_covariance, ou_rates, ou_variances, ring_kernel

FS, T, N = 10.0, 6.0, 8  # raw rate (Hz), spin period (s), circles per ring
SIGMA_RAW, FK, SLOPE = 1.0, 0.5, 1.2


def _layout():
    """Three rings of one pointing period each (N T), 6 in-patch samples per circle."""
    phase_t = 1.3 + np.arange(6) / FS
    period = N * T
    first = np.concatenate([r * period + phase_t for r in range(3)])
    ring = np.repeat(np.arange(3), phase_t.size)
    return phase_t, first, ring


def _raw_times(first, ring):
    return np.concatenate(
        [(np.arange(N)[:, None] * T + first[ring == r][None, :]).ravel() for r in range(3)]
    )


def _average(raw, ring):
    out, pos = [], 0
    for r in range(3):
        k = int(np.sum(ring == r))
        out.append(raw[..., pos : pos + N * k].reshape(*raw.shape[:-1], N, k).mean(axis=-2))
        pos += N * k
    return np.concatenate(out, axis=-1)


def test_ring_kernel_equals_brute_force_double_sum():
    lam = np.array([1e-4, 0.03, 0.4, 7.0, 300.0])
    delta = np.array([0.0, 0.37, -1.9, 5.5])
    got = ring_kernel(delta, lam, N, T)
    c = np.arange(N)
    for i, d in enumerate(delta):
        diff = (c[:, None] - c[None, :]) * T + d
        want = np.exp(-lam[None, None, :] * np.abs(diff)[..., None]).mean(axis=(0, 1))
        np.testing.assert_allclose(got[i], want, rtol=1e-12, atol=1e-300)


def test_ring_averaged_noise_matches_explicit_average_of_every_circle_noise():
    """Monte Carlo: the simulator's ring-mode 1/f noise vs explicitly averaging an
    independent every-circle draw (dense Cholesky of the raw covariance), and the
    closed form within a ring."""
    phase_t, first, ring = _layout()
    raw_t = _raw_times(first, ring)
    f_min = 1.0 / (raw_t[-1] - raw_t[0])
    lam = ou_rates(FS, f_min)
    v = ou_variances(lam, SIGMA_RAW, FS, FK, SLOPE)
    raw_cov = noise_covariance(raw_t[:, None] - raw_t[None, :], lam, v, 0.0, 1, T)
    chol = np.linalg.cholesky(raw_cov + 1e-12 * np.eye(raw_t.size))
    m = 2000
    rng = np.random.default_rng(3)
    explicit = _average((chol @ rng.standard_normal((raw_t.size, m))).T, ring)
    # the m simulator draws in one call: the three rings repeated m times, a gap after each
    # repetition over which every OU component forgets (exp(-lambda gap) < 4e-31; the
    # simulator is exact across gaps), so the repetitions are m independent draws
    gap = 3 * N * T + 70.0 / lam.min()  # about 16000 s: the times stay exact to 1e-8 s
    reps = np.arange(m)[:, None]
    first_m, ring_m = (first[None, :] + gap * reps).ravel(), (ring[None, :] + 3 * reps).ravel()
    sim = ring_averaged_one_over_f(first_m, ring_m, N, T, SIGMA_RAW, FS, FK, SLOPE, rng, f_min)
    sim = sim.reshape(m, first.size)
    c_sim, c_exp = np.cov(sim.T), np.cov(explicit.T)
    truth = _average(_average(raw_cov, ring).T, ring)  # the averaged raw covariance
    se = np.sqrt((np.outer(np.diag(truth), np.diag(truth)) + truth**2) / m)
    assert np.max(np.abs(c_sim - truth) / se) < 5.0
    assert np.max(np.abs(c_exp - truth) / se) < 5.0
    assert np.max(np.abs(c_sim - c_exp) / (math.sqrt(2) * se)) < 5.0
    # the closed form of one ring's block
    closed = noise_covariance(phase_t[:, None] - phase_t[None, :], lam, v, 0.0, N, T)
    np.testing.assert_allclose(truth[:6, :6], closed, rtol=1e-10)
    # the ring average keeps the slow power as a per-ring offset: far above raw / N
    assert np.mean(np.diag(truth)) > 3.0 * np.sum(v) / N


def test_simulated_ring_mode_offsets_are_the_ring_average_of_the_raw_process():
    """Jupiter I, ring mode, f_knee 0.1 Hz: the ring offsets have the variance of the
    ring-averaged raw process (sigma_raw = sigma sqrt(N)), ~N times the old draw's. A
    2 deg patch (59 rings, 2655 samples; the paper's 4.15 deg simulates 4.5x the raw
    samples for the same claim, issue 27)."""
    from beaminfer.config.scenario import load, with_overrides
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import simulate_transit
    from beaminfer.simulate.transits import find_transits

    sc = load(MODELS / "paper_jupiter1_elliptical.toml")
    sc = with_overrides(
        sc, noise={"f_knee_hz": 0.1, "slope": 1.0}, scanning={"patch_half_width_deg": 2.0}
    )
    geom = build_geometry(sc)
    rings = find_transits(geom, "jupiter", sc.beam.x_star, math.radians(2.0))[0]
    ds = simulate_transit(sc, geom, "jupiter", 1, rings, 7)
    a = ds.attrs
    n_c = a["circles_per_ring"]
    assert a["noise_circles_averaged"] == n_c == 120
    assert a["noise_white_raw_mk"] == a["noise_sigma_mk"] * math.sqrt(n_c)
    lam = ou_rates(a["sample_rate_hz"], a["noise_f_min_hz"])
    v = ou_variances(lam, a["noise_white_raw_mk"], a["sample_rate_hz"], 0.1, 1.0)
    t = ds.spin_phase_rad.values / (2 * math.pi) * a["spin_period_s"]
    r = ds.ring.values
    means, model = [], []
    for ring_id in np.unique(r):
        tt = t[r == ring_id]
        c = noise_covariance(tt[:, None] - tt[None, :], lam, v, a["noise_sigma_mk"] ** 2, n_c, 60.0)
        means.append(np.mean(ds.noise_mk.values[r == ring_id]))
        model.append(np.mean(c))
    ratio = np.mean(np.square(means)) / np.mean(model)
    assert 0.4 < ratio < 2.5, ratio
