"""Simple-circle mode of the scanning law: one boresight circle per ring.

The simulator follows every spin circle of a ring (:mod:`beaminfer.geometry.scanning`);
the far-sidelobe straylight and the CMB-convolution studies need only one circle
per spin axis, sampled uniformly in spin phase,

    phi_j = 2 pi j / N,    j = 0 .. N-1,    N = round(360 * 60' sin(alpha) / step),

one sample per ``step`` of boresight arc. On the ring basis (s, e1, e2) of
:func:`~beaminfer.geometry.scanning.ring_basis`, the telescope frame of
:func:`~beaminfer.geometry.frames.telescope_frame` has coefficients that depend on
phi and alpha only, with w = cos(phi) e1 + sin(phi) e2:

    z_T = cos(alpha) s + sin(alpha) w
    x_T = sin(alpha) s - cos(alpha) w
    y_T = sin(phi) e1 - cos(phi) e2,

so the frames of a block of rings are one matrix product of those coefficients
(:func:`frame_coefficients`) with the rings' bases (:func:`ring_bases`).
"""

from __future__ import annotations

import numpy as np

from beaminfer.geometry.frames import telescope_frame
from beaminfer.geometry.scanning import ring_basis

#: Minutes of arc in a full circle.
ARCMIN_PER_TURN = 360.0 * 60.0


def samples_per_circle(alpha_rad: float, step_arcmin: float) -> int:
    """Samples N along a boresight circle, one per ``step_arcmin`` of arc.

    N = round(360 * 60 sin(alpha) / step): the circle's circumference is
    2 pi sin(alpha) on the unit sphere.

    Parameters
    ----------
    alpha_rad : float
        Angle between spin axis and boresight.
    step_arcmin : float
        Boresight arc between samples.

    Returns
    -------
    int
    """
    return int(round(ARCMIN_PER_TURN * np.sin(alpha_rad) / step_arcmin))


def spin_phases(n: int) -> np.ndarray:
    """Spin phases phi_j = 2 pi j / n (rad), j = 0 .. n-1, of one circle's samples."""
    return 2.0 * np.pi * np.arange(n) / n


def ring_bases(s) -> np.ndarray:
    """Ring bases as matrices: rows (s, e1, e2) of :func:`~beaminfer.geometry.scanning.ring_basis`.

    Parameters
    ----------
    s : array_like, shape (n, 3)
        Unit spin axes.

    Returns
    -------
    numpy.ndarray, shape (n, 3, 3)
        ``basis[k] @ g`` is a direction g on ring k's (s, e1, e2) axes.
    """
    s = np.asarray(s, dtype=float)
    e1, e2 = ring_basis(s)
    return np.stack([s, e1, e2], axis=1)


def frame_coefficients(alpha_rad: float, phase_rad) -> np.ndarray:
    """Telescope axes along the circle on the ring basis (module notes).

    :func:`~beaminfer.geometry.frames.telescope_frame` evaluated on the unit basis
    (s, e1, e2) = identity.

    Parameters
    ----------
    alpha_rad : float
        Angle between spin axis and boresight.
    phase_rad : array_like, shape (m,)
        Spin phases of the samples.

    Returns
    -------
    numpy.ndarray, shape (3, m, 3)
        ``coef[a, j]`` = axis a (x_T, y_T, z_T) of sample j on (s, e1, e2).
    """
    basis = np.eye(3)
    return np.stack(telescope_frame(basis[0], basis[1], basis[2], alpha_rad, phase_rad))


def circle_frames(s, alpha_rad: float, phase_rad) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Telescope frames of one circle per spin axis, in the sky frame.

    Parameters
    ----------
    s : array_like, shape (n, 3)
        Unit spin axes, one per circle.
    alpha_rad : float
        Angle between spin axis and boresight.
    phase_rad : array_like, shape (m,)
        Spin phases of the samples (the same on every circle).

    Returns
    -------
    x_t, y_t, z_t : numpy.ndarray, shape (n, m, 3)
        ``coef[a] @ ring_bases(s)`` for each axis a.
    """
    basis = ring_bases(s)
    coef = frame_coefficients(alpha_rad, phase_rad)
    return tuple(coef[k] @ basis for k in range(3))
