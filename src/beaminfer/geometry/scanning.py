"""Scanning law: spin axis per pointing period (ring), spin phase, boresight.

A *ring* is one pointing period: the spin axis s is fixed while the spacecraft
spins at ``spin_rate_rpm`` and the boresight p, at angle alpha from s, draws
the same circle again and again. Between rings the spin axis is repointed.

Ring basis (e1, e2, s), right-handed: e1 is the ecliptic north pole projected
perpendicular to s, e2 = s x e1. The spin phase phi is measured from e1
towards e2, so p(phi) = cos(alpha) s + sin(alpha) (cos(phi) e1 + sin(phi) e2).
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
    """Spin axes and ring bases of a set of pointing periods."""

    index: np.ndarray  # ring number since mission start
    jd_start: np.ndarray  # TDB Julian date of each ring's start
    s: np.ndarray  # (n, 3) spin axis
    e1: np.ndarray  # (n, 3)
    e2: np.ndarray  # (n, 3)

    def __len__(self) -> int:
        return len(self.index)

    def take(self, sel) -> Rings:
        return Rings(self.index[sel], self.jd_start[sel], self.s[sel], self.e1[sel], self.e2[sel])


def ring_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(e1, e2) for spin axes s: e1 = north projected perpendicular to s, e2 = s x e1."""
    e1 = ECLIPTIC_NORTH - (s @ ECLIPTIC_NORTH)[..., None] * s
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(s, e1)
    return e1, e2


def _longitude_unit(lon_rad: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(lon_rad), np.sin(lon_rad), np.zeros_like(lon_rad)], axis=-1)


def spin_axes(law: ScanLaw, orbit: Orbit, jd_mission_start: float, ring_index) -> Rings:
    """Spin axes of the given rings (ring k starts at jd_mission_start + k * period)."""
    k = np.asarray(ring_index, dtype=np.int64)
    period_d = law.pointing_period_h / 24.0
    jd = jd_mission_start + k * period_d
    if law.spin_axis_law == "antisolar":
        a = orbit.antisolar_unit(jd)
        a[..., 2] = 0.0  # keep the nominal axis in the ecliptic
        a /= np.linalg.norm(a, axis=-1, keepdims=True)
    elif law.spin_axis_law == "fixed_step":
        a0 = orbit.antisolar_unit(np.array([jd_mission_start]))[0]
        lon0 = np.arctan2(a0[1], a0[0])
        a = _longitude_unit(lon0 + k * law.repointing_step_arcmin * RAD_PER_ARCMIN)
    else:  # validated by the scenario loader
        raise ValueError(law.spin_axis_law)
    if law.precession_amplitude_deg:
        amp = np.deg2rad(law.precession_amplitude_deg)
        psi = 2.0 * np.pi * (jd - jd_mission_start) / law.precession_period_days
        psi = psi + np.deg2rad(law.precession_phase_deg)
        n = np.broadcast_to(ECLIPTIC_NORTH, a.shape)
        t = np.cross(a, n)
        s = np.cos(amp) * a + np.sin(amp) * (np.cos(psi)[:, None] * n + np.sin(psi)[:, None] * t)
    else:
        s = a
    s = s / np.linalg.norm(s, axis=-1, keepdims=True)
    e1, e2 = ring_basis(s)
    return Rings(k, jd, s, e1, e2)


def n_rings(law: ScanLaw, duration_days: float) -> int:
    """Number of pointing periods in the mission."""
    return int(np.floor(duration_days * 24.0 / law.pointing_period_h + 1e-9))
