"""The precessing-spin law (LiteBIRD) against an independent rotation composition."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from beaminfer.geometry.precession import (
    boresight_frames,
    detector_axes,
    max_angular_speed,
    phase_rad,
    precession_basis,
)

KAPPA, BETA = math.radians(45.0), math.radians(50.0)
T_PREC, T_SPIN = 192.348 * 60.0, 60.0 / 0.05
YEAR_S = 365.25 * 86400.0
ARCMIN = math.radians(1.0 / 60.0)


def attitude(t_s, lon0, phi_p0, phi_s0):
    """Rz(lambda) Rx(phi_p) Ry(90 - kappa) Rz(phi_s + 90) Ry(beta) Rz(180), with scipy."""
    lam = lon0 + 2.0 * np.pi * t_s / YEAR_S
    phi_p = 2.0 * np.pi * t_s / T_PREC + phi_p0
    phi_s = 2.0 * np.pi * t_s / T_SPIN + phi_s0
    n = t_s.size
    rots = [
        Rotation.from_euler("z", np.asarray(lam)[:, None]),
        Rotation.from_euler("x", np.asarray(phi_p)[:, None]),
        Rotation.from_euler("y", np.asarray(np.full(n, np.pi / 2 - KAPPA))[:, None]),
        Rotation.from_euler("z", np.asarray(phi_s + np.pi / 2)[:, None]),
        Rotation.from_euler("y", np.asarray(np.full(n, BETA))[:, None]),
        Rotation.from_euler("z", np.asarray(np.full(n, np.pi))[:, None]),
    ]
    out = rots[0]
    for r in rots[1:]:
        out = out * r
    return out.as_matrix()  # columns: x_T, y_T, z_T in the sky


def angle(u, v):
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


@pytest.mark.parametrize("phases", [(0.3, 0.0, 0.0), (2.0, 1.1, -2.5)])
def test_boresight_path_over_a_day_matches_rotation_composition(phases):
    lon0, phi_p0, phi_s0 = phases
    t = np.arange(0.0, 86400.0, 1.0)
    lam = lon0 + 2.0 * np.pi * t / YEAR_S
    a = np.stack([np.cos(lam), np.sin(lam), np.zeros_like(lam)], -1)
    x_t, y_t, z_t = boresight_frames(
        a,
        t,
        kappa_rad=KAPPA,
        beta_rad=BETA,
        precession_s=T_PREC,
        spin_s=T_SPIN,
        phi_p0=phi_p0,
        phi_s0=phi_s0,
    )
    m = attitude(t, lon0, phi_p0, phi_s0)
    assert np.max(angle(z_t, m[..., 2])) < 0.1 * ARCMIN
    assert np.max(angle(x_t, m[..., 0])) < 0.1 * ARCMIN
    assert np.max(angle(y_t, m[..., 1])) < 0.1 * ARCMIN
    # the law's angles: boresight beta from the spin axis, spin axis kappa from a
    s, _, _ = precession_basis(a, KAPPA, phase_rad(t, T_PREC, phi_p0))
    np.testing.assert_allclose(angle(s, a), KAPPA, atol=1e-12)
    np.testing.assert_allclose(angle(z_t, s), BETA, atol=1e-12)
    # periods: after one spin period the boresight has come round (the axis has moved)
    i = int(T_SPIN)
    step = angle(z_t[i:], z_t[:-i])
    assert np.max(step) < 2 * np.pi / T_PREC * T_SPIN * 1.01


def test_detector_axes_and_speed_bound():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 86400.0, 2000))
    lam = 2.0 * np.pi * t / YEAR_S
    a = np.stack([np.cos(lam), np.sin(lam), np.zeros_like(lam)], -1)
    kw = dict(kappa_rad=KAPPA, beta_rad=BETA, precession_s=T_PREC, spin_s=T_SPIN)
    frames = boresight_frames(a, t, phi_p0=0.0, phi_s0=0.0, **kw)
    rd = Rotation.from_euler("zyz", [0.4, math.radians(8.0), -0.1]).as_matrix()
    xd, yd, zd = detector_axes(*frames, rd)
    m = attitude(t, 0.0, 0.0, 0.0) @ rd
    assert np.max(angle(zd, m[..., 2])) < 1e-9
    assert np.max(angle(xd, m[..., 0])) < 1e-9
    np.testing.assert_allclose(np.sum(xd * yd, -1), 0.0, atol=1e-12)
    # no line of sight moves faster than the bound
    dt = 0.01
    later = boresight_frames(a, t + dt, phi_p0=0.0, phi_s0=0.0, **kw)
    speed = angle(detector_axes(*later, rd)[2], zd) / dt
    assert np.max(speed) <= max_angular_speed(T_PREC, T_SPIN)
    assert np.max(speed) > 0.5 * max_angular_speed(T_PREC, T_SPIN)
