"""Synthetic pointing streams: a litebird_sim-like scan and frames with a set planet offset.

Used by the worked example of docs/ingest.md, the tests and the benchmark.

:func:`spin_precession_quaternions` is a continuous scan (no repointing rings): the spin
axis precesses at ``precession_deg`` about the anti-solar direction a, the boresight
spins at ``alpha_deg`` about it (LiteBIRD: 45 deg, 192.348 min; 50 deg, 20 min).
:func:`frames_seeing` builds detector frames in which a given direction g has the
direction cosines (x, y) asked for.
"""

from __future__ import annotations

import numpy as np

from beaminfer.constants import SECONDS_PER_DAY
from beaminfer.ingest import quaternions as quat


def _perp_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    north = np.array([0.0, 0.0, 1.0])
    u = north - (a @ north)[..., None] * a
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return u, np.cross(a, u)


def spin_precession_quaternions(
    jd_tdb,
    antisolar,
    *,
    precession_deg: float = 45.0,
    precession_period_min: float = 192.348,
    alpha_deg: float = 50.0,
    spin_period_min: float = 20.0,
    phase0_rad: float = 0.0,
) -> np.ndarray:
    """Boresight-frame quaternions of a spin + precession scan.

    The spin axis s = cos(b) a + sin(b) (cos(psi) u + sin(psi) v), psi = 2 pi t / T_prec,
    (u, v, a) the basis of the anti-solar direction a (u towards the ecliptic north);
    the frame is the telescope frame of docs/conventions.md about s with spin phase
    phi = 2 pi t / T_spin + phase0: z_T = cos(alpha) s + sin(alpha) w, x_T = unit of s
    projected perpendicular to z_T, y_T = z_T x x_T.

    Parameters
    ----------
    jd_tdb : array_like, shape (n,)
        TDB Julian dates.
    antisolar : array_like, shape (n, 3) or (3,)
        Anti-solar unit directions (ecliptic).
    precession_deg, precession_period_min, alpha_deg, spin_period_min : float
        The scanning law.
    phase0_rad : float
        Spin phase at t = 0.

    Returns
    -------
    numpy.ndarray, shape (n, 4)
        Frame-to-ecliptic quaternions, scalar last.
    """
    jd = np.asarray(jd_tdb, dtype=float)
    t_min = (jd - jd[0]) * SECONDS_PER_DAY / 60.0
    a = np.broadcast_to(np.asarray(antisolar, dtype=float), (jd.size, 3))
    u, v = _perp_basis(a)
    psi = 2.0 * np.pi * t_min / precession_period_min
    b = np.radians(precession_deg)
    s = np.cos(b) * a + np.sin(b) * (np.cos(psi)[:, None] * u + np.sin(psi)[:, None] * v)
    e1, e2 = _perp_basis(s)
    phi = 2.0 * np.pi * t_min / spin_period_min + phase0_rad
    w = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    wp = -np.sin(phi)[:, None] * e1 + np.cos(phi)[:, None] * e2
    al = np.radians(alpha_deg)
    z_t = np.cos(al) * s + np.sin(al) * w
    x_t = np.sin(al) * s - np.cos(al) * w
    return quat.from_axes(x_t, -wp, z_t)


def frames_seeing(g, x, y) -> np.ndarray:
    """Quaternions of detector frames in which the unit directions g have cosines (x, y).

    Parameters
    ----------
    g : array_like, shape (n, 3)
        Unit directions (ecliptic), e.g. a planet's.
    x, y : array_like, shape (n,)
        The direction cosines g.x_D, g.y_D wanted (x^2 + y^2 < 1; z > 0).

    Returns
    -------
    numpy.ndarray, shape (n, 4)
        Frame-to-ecliptic quaternions: F = R0 P, R0 = (u, v, g) and P the rotation
        taking w = (x, y, z) to the z axis, so that F^T g = w.
    """
    g = np.asarray(g, dtype=float)
    u, v = _perp_basis(g)
    q0 = quat.from_axes(u, v, g)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    w = np.stack([x, y, np.sqrt(1.0 - x * x - y * y)], axis=-1)
    axis = np.cross(w, [0.0, 0.0, 1.0])
    sin_t = np.linalg.norm(axis, axis=-1, keepdims=True)
    theta = np.arctan2(sin_t[:, 0], w[:, 2])
    k = axis / np.where(sin_t > 0, sin_t, 1.0)
    p = np.concatenate([k * np.sin(theta / 2)[:, None], np.cos(theta / 2)[:, None]], axis=-1)
    return quat.normalise(quat.multiply(q0, p))
