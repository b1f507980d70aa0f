"""A self-contained scanning law for the straylight prototype (one circle per ring).

Spin axis s: the anti-solar direction seen from the spacecraft, projected on
the ecliptic, repointed every ``ring_hours``; optionally precessing about it
with half-opening ``precession_deg`` and period ``precession_period_days``:
s = cos(beta) a + sin(beta) (cos(psi) e_1 + sin(psi) e_2), with a the anti-solar
unit vector, e_1 = z_ecl x a (in the ecliptic), e_2 = z_ecl, psi = 2 pi t / P + psi_0.
Boresight p at ``alpha_deg`` from s: p = cos(alpha) s + sin(alpha) (cos(w) u +
sin(w) v), u the unit vector towards the ecliptic north pole orthogonal to s,
v = s x u, w the spin phase. One circle per ring is sampled every
``sample_arcmin`` of arc on the sky (the paper's 5'): the far-sidelobe signal
changes on time scales of hours, so the 60 circles of an hourly ring at 1 rpm
see the same straylight.

The ring basis and the telescope frames are the simulator's (beaminfer.geometry); the
spin-axis law keeps one circle per ring, which is all the far sidelobes need.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.constants import L2_DISTANCE_KM
from beaminfer.errors import ScenarioError
from beaminfer.geometry.frames import telescope_frame
from beaminfer.geometry.scanning import ring_basis

#: Default start of the observations (TDB): the start of Planck's first survey,
#: 2009 August 13; the paper names no date.
DEFAULT_START = "2009-08-13T00:00:00"


@dataclass(frozen=True)
class SimpleScan:
    """Scanning parameters; see the module notes for the law."""

    start: str = DEFAULT_START
    duration_days: float = 365.25
    ring_hours: float = 1.0
    alpha_deg: float = 80.0
    sample_arcmin: float = 5.0
    precession_deg: float = 0.0
    precession_period_days: float = 182.625
    precession_phase_deg: float = 0.0
    l2_distance_km: float = L2_DISTANCE_KM

    def __post_init__(self):
        for name in ("duration_days", "ring_hours", "sample_arcmin", "precession_period_days"):
            if not (getattr(self, name) > 0.0):
                raise ScenarioError(f"straylight.{name}={getattr(self, name)} must be > 0")
        if not (0.0 < self.alpha_deg < 180.0):
            raise ScenarioError(f"straylight.alpha_deg={self.alpha_deg} must be in (0, 180)")
        if not (0.0 <= self.precession_deg < 90.0):
            raise ScenarioError(
                f"straylight.precession_deg={self.precession_deg} must be in [0, 90)"
            )
        if self.n_rings < 1:
            raise ScenarioError("straylight.duration_days is shorter than one ring")

    @property
    def n_rings(self) -> int:
        """Number of rings (spin-axis positions)."""
        return int(round(self.duration_days * 24.0 / self.ring_hours))

    @property
    def n_per_ring(self) -> int:
        """Samples along the circle, one per ``sample_arcmin`` of arc."""
        arc_arcmin = 360.0 * 60.0 * np.sin(np.deg2rad(self.alpha_deg))
        return max(8, int(round(arc_arcmin / self.sample_arcmin)))

    def ring_times(self):
        """Start time of each ring, astropy Time (TDB)."""
        import astropy.units as u
        from astropy.time import Time

        try:
            t0 = Time(self.start, scale="tdb")
        except ValueError as exc:
            raise ScenarioError(f"straylight.start={self.start!r} is not a date: {exc}") from None
        return t0 + (np.arange(self.n_rings) * self.ring_hours) * u.hour

    def spin_axes(self, sun_direction) -> np.ndarray:
        """Spin axes (n_rings, 3) from the Sun directions seen from the spacecraft."""
        a = -np.asarray(sun_direction, dtype=float).copy()
        a[:, 2] = 0.0
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        if self.precession_deg == 0.0:
            return a
        zhat = np.array([0.0, 0.0, 1.0])
        e1 = np.cross(zhat, a)
        t_days = np.arange(a.shape[0]) * self.ring_hours / 24.0
        psi = 2 * np.pi * t_days / self.precession_period_days + np.deg2rad(
            self.precession_phase_deg
        )
        b = np.deg2rad(self.precession_deg)
        s = np.cos(b) * a + np.sin(b) * (np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * zhat)
        return s / np.linalg.norm(s, axis=1, keepdims=True)

    def ring_bases(self, spin_axes) -> np.ndarray:
        """Per-ring bases (n, 3, 3): rows s, u (towards the ecliptic pole), v = s x u.

        The ring basis (s, e1, e2) of :func:`beaminfer.geometry.scanning.ring_basis`.
        """
        s = np.asarray(spin_axes, dtype=float)
        e1, e2 = ring_basis(s)
        return np.stack([s, e1, e2], axis=1)

    def frame_coefficients(self) -> np.ndarray:
        """Telescope axes along the circle on the ring basis: (3 axes x_T y_T z_T, n, 3 s u v).

        :func:`beaminfer.geometry.frames.telescope_frame` evaluated on the unit ring basis:
        z_T = cos(a) s + sin(a) r, x_T = sin(a) s - cos(a) r, y_T = sin(w) u - cos(w) v,
        with r = cos(w) u + sin(w) v.
        """
        w = np.arange(self.n_per_ring) * (2.0 * np.pi / self.n_per_ring)
        basis = np.eye(3)
        return np.stack(
            telescope_frame(basis[0], basis[1], basis[2], np.deg2rad(self.alpha_deg), w)
        )

    def telescope_frames(self, spin_axes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_T, y_T, z_T), each (n_rings_block, n_per_ring, 3), for one circle per ring."""
        basis = self.ring_bases(spin_axes)
        coef = self.frame_coefficients()
        return tuple(coef[k] @ basis for k in range(3))
