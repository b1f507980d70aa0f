"""Rotation quaternions, scalar last (v1, v2, v3, w), as litebird_sim and scipy store them.

A pointing quaternion q rotates the detector frame into the sky frame: the detector's
axes x_D, y_D, z_D (z_D the line of sight) are the columns of the rotation matrix R(q).
"""

from __future__ import annotations

import numpy as np


def normalise(q) -> np.ndarray:
    """Unit quaternions, (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def multiply(a, b) -> np.ndarray:
    """Hamilton product a b of quaternions (..., 4): first b, then a."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def axes(q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame's axes x, y, z in the sky (the columns of R(q)), each (..., 3).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Unit quaternions, scalar last.

    Returns
    -------
    x, y, z : numpy.ndarray, shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    ax = np.stack([1 - 2 * (yy + zz), 2 * (xy + wz), 2 * (xz - wy)], axis=-1)
    ay = np.stack([2 * (xy - wz), 1 - 2 * (xx + zz), 2 * (yz + wx)], axis=-1)
    az = np.stack([2 * (xz + wy), 2 * (yz - wx), 1 - 2 * (xx + yy)], axis=-1)
    return ax, ay, az


def from_axes(x_axis, y_axis, z_axis) -> np.ndarray:
    """The quaternions of frames given by their axes in the sky (columns of R).

    Parameters
    ----------
    x_axis, y_axis, z_axis : array_like, shape (..., 3)
        Orthonormal right-handed axes.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        Unit quaternions, scalar last.
    """
    from scipy.spatial.transform import Rotation

    m = np.stack([x_axis, y_axis, z_axis], axis=-1)
    shape = m.shape[:-2]
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    return q.reshape(*shape, 4)


def from_matrix(m) -> np.ndarray:
    """The quaternion of one rotation matrix (3, 3), scalar last."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(m, dtype=float)).as_quat()


def _about(axis: int, angle) -> np.ndarray:
    half = 0.5 * np.asarray(angle, dtype=float)
    q = np.zeros((*half.shape, 4))
    q[..., axis] = np.sin(half)
    q[..., 3] = np.cos(half)
    return q


def from_angles(theta_rad, phi_rad, psi_rad) -> np.ndarray:
    """Quaternions of detector frames given as (theta, phi, psi), litebird_sim's convention.

    z_D = (sin theta cos phi, sin theta sin phi, cos theta); the detector's x axis is
    x_D = cos(psi) East + sin(psi) North, East = dz/dphi / sin(theta), North = -dz/dtheta
    (litebird_sim's ``polarization_angle``); y_D = z_D x x_D. The rotation is
    Rz(phi) Ry(theta) Rz(psi + pi/2).

    Parameters
    ----------
    theta_rad, phi_rad, psi_rad : array_like, shape (n,)
        Colatitude, longitude and orientation angle.

    Returns
    -------
    numpy.ndarray, shape (n, 4)
    """
    return multiply(
        multiply(_about(2, phi_rad), _about(1, theta_rad)),
        _about(2, np.asarray(psi_rad) + np.pi / 2),
    )


def slerp(t_knots, q_knots, t) -> np.ndarray:
    """Spherical linear interpolation of quaternions sampled at ``t_knots`` to times ``t``.

    Parameters
    ----------
    t_knots : array_like, shape (m,)
        Increasing times of the knots (m >= 2).
    q_knots : array_like, shape (m, 4)
        Unit quaternions at the knots.
    t : array_like, shape (n,)
        Times inside [t_knots[0], t_knots[-1]].

    Returns
    -------
    numpy.ndarray, shape (n, 4)
    """
    tk = np.asarray(t_knots, dtype=float)
    qk = normalise(q_knots)
    t = np.asarray(t, dtype=float)
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
    f = ((t - tk[i]) / (tk[i + 1] - tk[i]))[:, None]
    a, b = qk[i], qk[i + 1]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)  # the short way round
    dot = np.abs(dot)
    omega = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_o = np.sin(omega)
    small = sin_o < 1e-12
    safe = np.where(small, 1.0, sin_o)
    wa = np.where(small, 1.0 - f, np.sin((1.0 - f) * omega) / safe)
    wb = np.where(small, f, np.sin(f * omega) / safe)
    return normalise(wa * a + wb * b)
