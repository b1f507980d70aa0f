"""Scanning law: spin axis per pointing period (ring), spin phase, boresight.

A *ring* is one pointing period: the spin axis s is fixed while the spacecraft
spins at ``spin_rate_rpm`` and the boresight p, at angle alpha from s, draws
the same circle again and again. Between rings the spin axis is repointed.

Spin-axis law (:class:`~beaminfer.config.scenario.ScanLaw`), ring k starting at
t_k = k P_ring after the mission start:

- nominal axis a_k: ``"antisolar"``, the anti-solar direction at t_k projected on
  the ecliptic (:func:`antisolar_axes`); ``"fixed_step"``, the ecliptic longitude
  lon_k = lon_0 + k delta (:func:`fixed_step_axes`);
- precession about a_k (:func:`precess`), half-opening beta, period P, phase psi_0:

      s_k = cos(beta) a_k + sin(beta) (cos(psi) n + sin(psi) a_k x n),
      psi = 2 pi t_k / P + psi_0,

  n the ecliptic north pole (psi = 0: the axis tilted towards the north).

Ring basis (e1, e2, s), right-handed: e1 is the ecliptic north pole projected
perpendicular to s, e2 = s x e1. The spin phase phi is measured from e1
towards e2, so p(phi) = cos(alpha) s + sin(alpha) (cos(phi) e1 + sin(phi) e2).

The ``"precessing"`` law (LiteBIRD) has no rings: every sample has its own pointing
(:mod:`beaminfer.geometry.precession`); its "rings" are chunks of ``pointing_period_h``
(the pointing model's offsets), their spin axes :func:`precess`'s at the chunk starts.

The simulator draws every ring (:func:`spin_axes`); the straylight and CMB studies
use the same law in the simple-circle mode of :mod:`beaminfer.geometry.circles`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.config.scenario import ScanLaw
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.geometry.ephemeris import Orbit

ECLIPTIC_NORTH = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Rings:
    """Spin axes and ring bases of a set of pointing periods.

    Attributes
    ----------
    index : numpy.ndarray of int, shape (n,)
        Ring number since the mission start.
    jd_start : numpy.ndarray, shape (n,)
        TDB Julian date of each ring's start.
    s, e1, e2 : numpy.ndarray, shape (n, 3)
        Spin axis and ring basis (:func:`ring_basis`).
    """

    index: np.ndarray
    jd_start: np.ndarray
    s: np.ndarray
    e1: np.ndarray
    e2: np.ndarray

    def __len__(self) -> int:
        return len(self.index)

    def take(self, sel) -> Rings:
        """The rings selected by ``sel`` (an index array, slice or boolean mask)."""
        return Rings(self.index[sel], self.jd_start[sel], self.s[sel], self.e1[sel], self.e2[sel])


def ring_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ring basis vectors of spin axes.

    e1 = unit(n - (s.n) s), the ecliptic north pole n projected perpendicular to s,
    and e2 = s x e1.

    Parameters
    ----------
    s : numpy.ndarray, shape (..., 3)
        Unit spin axes (not along the ecliptic poles).

    Returns
    -------
    e1, e2 : numpy.ndarray, shape (..., 3)
    """
    e1 = ECLIPTIC_NORTH - (s @ ECLIPTIC_NORTH)[..., None] * s
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(s, e1)
    return e1, e2


def _longitude_unit(lon_rad: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(lon_rad), np.sin(lon_rad), np.zeros_like(lon_rad)], axis=-1)


def antisolar_axes(antisolar) -> np.ndarray:
    """Nominal spin axes of the ``"antisolar"`` law: a = unit(a_x, a_y, 0).

    Parameters
    ----------
    antisolar : array_like, shape (..., 3)
        Anti-solar directions seen from the spacecraft at the ring starts.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The directions projected on the ecliptic and normalised.
    """
    a = np.array(antisolar, dtype=float)
    a[..., 2] = 0.0  # keep the nominal axis in the ecliptic
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    return a


def fixed_step_axes(lon0_rad: float, ring_index, step_arcmin: float) -> np.ndarray:
    """Nominal spin axes of the ``"fixed_step"`` law, in the ecliptic.

    a_k = (cos lon_k, sin lon_k, 0) with lon_k = lon_0 + k delta.

    Parameters
    ----------
    lon0_rad : float
        Ecliptic longitude lon_0 of ring 0.
    ring_index : array_like of int, shape (n,)
        Ring numbers k.
    step_arcmin : float
        Longitude step delta per ring.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
    """
    k = np.asarray(ring_index)
    return _longitude_unit(lon0_rad + k * step_arcmin * RAD_PER_ARCMIN)


def precess(a: np.ndarray, law: ScanLaw, t_days) -> np.ndarray:
    """Spin axes s precessing about the nominal axes a (module notes).

    s = unit(cos(beta) a + sin(beta) (cos(psi) n + sin(psi) a x n)),
    psi = 2 pi t / P + psi_0, with beta, P and psi_0 the law's
    ``precession_amplitude_deg``, ``precession_period_days`` and
    ``precession_phase_deg``; s = unit(a) when beta = 0.

    Parameters
    ----------
    a : numpy.ndarray, shape (n, 3)
        Nominal unit axes in the ecliptic.
    law : ScanLaw
        The scanning law.
    t_days : array_like, shape (n,)
        Time t of each ring since the mission start, days.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Unit spin axes.
    """
    if law.precession_amplitude_deg:
        amp = np.deg2rad(law.precession_amplitude_deg)
        psi = 2.0 * np.pi * np.asarray(t_days) / law.precession_period_days
        psi = psi + np.deg2rad(law.precession_phase_deg)
        n = np.broadcast_to(ECLIPTIC_NORTH, a.shape)
        t = np.cross(a, n)
        s = np.cos(amp) * a + np.sin(amp) * (np.cos(psi)[:, None] * n + np.sin(psi)[:, None] * t)
    else:
        s = a
    return s / np.linalg.norm(s, axis=-1, keepdims=True)


def spin_axes(law: ScanLaw, orbit: Orbit, jd_mission_start: float, ring_index) -> Rings:
    """Spin axes and ring bases of the simulator's rings.

    Ring k starts at t_k = jd_mission_start + k P_ring (P_ring = ``pointing_period_h``).
    The ``"antisolar"`` law takes the orbit's anti-solar direction at t_k, the
    ``"fixed_step"`` law starts from the anti-solar longitude at the mission start
    and steps by ``repointing_step_arcmin``; then :func:`precess` and
    :func:`ring_basis`.

    Parameters
    ----------
    law : ScanLaw
        The scanning law.
    orbit : Orbit
        The spacecraft's orbit.
    jd_mission_start : float
        TDB Julian date of the start of ring 0.
    ring_index : array_like of int, shape (n,)
        Ring numbers k.

    Returns
    -------
    Rings
    """
    k = np.asarray(ring_index, dtype=np.int64)
    period_d = law.pointing_period_h / 24.0
    jd = jd_mission_start + k * period_d
    if law.spin_axis_law in ("antisolar", "precessing"):  # precessing: s at the ring starts
        a = antisolar_axes(orbit.antisolar_unit(jd))
    elif law.spin_axis_law == "fixed_step":
        a0 = orbit.antisolar_unit(np.array([jd_mission_start]))[0]
        a = fixed_step_axes(np.arctan2(a0[1], a0[0]), k, law.repointing_step_arcmin)
    else:  # validated by the scenario loader
        raise ValueError(law.spin_axis_law)
    s = precess(a, law, jd - jd_mission_start)
    e1, e2 = ring_basis(s)
    return Rings(k, jd, s, e1, e2)


def n_rings(law: ScanLaw, duration_days: float) -> int:
    """Number of whole pointing periods in ``duration_days``: floor(24 T / P_ring)."""
    return int(np.floor(duration_days * 24.0 / law.pointing_period_h + 1e-9))
