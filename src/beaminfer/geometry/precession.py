"""Precessing-spin scanning law (LiteBIRD, CORE, PICO): continuous pointing, no rings.

The spin axis s precesses about the anti-solar axis a at the opening angle kappa with
period T_p; the spacecraft spins about s with period T_s; the boresight p is at angle
beta from s. Times t are seconds since the mission start; a is the anti-solar
direction projected on the ecliptic (:func:`~beaminfer.geometry.scanning.antisolar_axes`),
n the ecliptic north pole, b = n x a (the ecliptic direction 90 deg east of a).

Precession phase and spin phase::

    phi_p(t) = 2 pi t / T_p + phi_p0,     phi_s(t) = 2 pi t / T_s + phi_s0.

Spin axis and its carried basis (e1, e2): the frame (s, e1, e2) at phi_p = 0,
s0 = cos(kappa) a + sin(kappa) n, e1_0 = b, e2_0 = s0 x b, rotated about a by phi_p
(right-handed)::

    s  = cos(kappa) a + sin(kappa) (cos(phi_p) n + sin(phi_p) a x n)
    e1 = cos(phi_p) b + sin(phi_p) n
    e2 = s x e1

so s is :func:`~beaminfer.geometry.scanning.precess`'s axis with beta -> kappa and
psi -> phi_p, now evaluated at every sample. Unlike the ring basis of
:func:`~beaminfer.geometry.scanning.ring_basis` (north projected on s), (e1, e2) turns
rigidly with the precession: the spacecraft is one rigid body whose angular velocity is
the spin's plus the precession's.

Boresight and telescope frame: :func:`~beaminfer.geometry.frames.telescope_frame` with
alpha -> beta and phi -> phi_s on (s, e1, e2)::

    z_T = p = cos(beta) s + sin(beta) w,   w = cos(phi_s) e1 + sin(phi_s) e2
    x_T = sin(beta) s - cos(beta) w,       y_T = z_T x x_T.

As rotations (scipy's ``Rotation``, active, applied right to left), with lambda the
ecliptic longitude of a, the attitude whose columns are (x_T, y_T, z_T) is::

    A(t) = Rz(lambda) Rx(phi_p) Ry(90 deg - kappa) Rz(phi_s + 90 deg) Ry(beta) Rz(180 deg)

(the test suite checks the two forms against each other).

Detector frame: a detector's axes (x_D, y_D, z_D), z_D its line of sight and x_D the
reference of its beam's orientation, are the columns of A(t) R_D, R_D the matrix of its
detector-to-boresight quaternion (litebird_sim's IMO ``quat``, scalar last):
x_D = sum_i R_D[i, 0] T_i, ... with T = (x_T, y_T, z_T) (:func:`detector_axes`).

Every line of sight moves at most at |omega| <= 2 pi / T_s + 2 pi / T_p rad/s
(:func:`max_angular_speed`; the annual motion of a adds 2e-7 rad/s).
"""

from __future__ import annotations

import numpy as np

from beaminfer.geometry.frames import telescope_frame

ECLIPTIC_NORTH = np.array([0.0, 0.0, 1.0])


def phase_rad(t_s, period_s: float, phase0_rad: float = 0.0) -> np.ndarray:
    """Phase 2 pi t / T + phi_0 (rad) of a uniform rotation of period ``period_s``.

    Parameters
    ----------
    t_s : array_like
        Seconds since the mission start.
    period_s : float
        The period T.
    phase0_rad : float
        The phase phi_0 at t = 0.

    Returns
    -------
    numpy.ndarray
    """
    t = np.asarray(t_s, dtype=float)
    # the whole turns removed first: t / T exact to ~1e-16 relative, then 2 pi times
    # the fraction, so the phase keeps its precision over years of seconds
    turns = t / period_s
    return 2.0 * np.pi * (turns - np.floor(turns)) + phase0_rad


def precession_basis(a, kappa_rad: float, phi_p_rad):
    """Spin axis s and its carried basis (e1, e2) (module notes).

    Parameters
    ----------
    a : array_like, shape (..., 3)
        Unit anti-solar axes in the ecliptic (z = 0).
    kappa_rad : float
        Opening angle kappa between s and a.
    phi_p_rad : array_like, shape (...)
        Precession phases phi_p.

    Returns
    -------
    s, e1, e2 : numpy.ndarray, shape (..., 3)
        A right-handed orthonormal frame (s, e1, e2), e2 = s x e1.
    """
    a = np.asarray(a, dtype=float)
    phi = np.asarray(phi_p_rad, dtype=float)[..., None]
    n = np.broadcast_to(ECLIPTIC_NORTH, a.shape)
    b = np.cross(n, a)
    c, sn = np.cos(phi), np.sin(phi)
    s = np.cos(kappa_rad) * a + np.sin(kappa_rad) * (c * n + sn * np.cross(a, n))
    e1 = c * b + sn * n
    return s, e1, np.cross(s, e1)


def boresight_frames(a, t_s, *, kappa_rad, beta_rad, precession_s, spin_s, phi_p0, phi_s0):
    """Telescope frames (x_T, y_T, z_T) of the precessing law at times ``t_s``.

    Parameters
    ----------
    a : array_like, shape (n, 3)
        Unit anti-solar axes in the ecliptic at the times.
    t_s : array_like, shape (n,)
        Seconds since the mission start.
    kappa_rad, beta_rad : float
        Precession opening angle and spin-boresight angle.
    precession_s, spin_s : float
        Precession period T_p and spin period T_s (s).
    phi_p0, phi_s0 : float
        Precession and spin phases at t = 0 (rad).

    Returns
    -------
    x_t, y_t, z_t : numpy.ndarray, shape (n, 3)
    """
    s, e1, e2 = precession_basis(a, kappa_rad, phase_rad(t_s, precession_s, phi_p0))
    return telescope_frame(s, e1, e2, beta_rad, phase_rad(t_s, spin_s, phi_s0))


def detector_axes(x_t, y_t, z_t, rot):
    """A detector's axes (x_D, y_D, z_D) in the sky: the columns of A R_D (module notes).

    Parameters
    ----------
    x_t, y_t, z_t : array_like, shape (..., 3)
        Telescope (boresight) frames.
    rot : array_like, shape (3, 3)
        R_D: the detector's axes on (x_T, y_T, z_T) as columns.

    Returns
    -------
    x_d, y_d, z_d : numpy.ndarray, shape (..., 3)
    """
    r = np.asarray(rot, dtype=float)
    t = np.stack([x_t, y_t, z_t], axis=-1)  # (..., 3 sky, 3 telescope axes)
    d = t @ r
    return d[..., 0], d[..., 1], d[..., 2]


def max_angular_speed(precession_s: float, spin_s: float) -> float:
    """Upper bound of any line of sight's angular speed: 2 pi / T_s + 2 pi / T_p (rad/s)."""
    return 2.0 * np.pi / spin_s + 2.0 * np.pi / precession_s
