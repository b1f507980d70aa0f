"""The straylight scan: the package's scanning law in its simple-circle mode.

Spin axis s (:mod:`beaminfer.geometry.scanning`, the ``"antisolar"`` law): the
anti-solar direction seen from the spacecraft, projected on the ecliptic, repointed
every ``ring_hours``; optionally precessing about it with half-opening
``precession_deg`` (beta) and period ``precession_period_days`` (P):

    s = cos(beta) a + sin(beta) (cos(psi) z_ecl x a + sin(psi) z_ecl),
    psi = 2 pi t / P + psi_0,

a the anti-solar unit vector, psi_0 = ``precession_phase_deg``. This phase is measured
from the ecliptic (z_ecl x a), the law's from the north pole: the law runs with its
phase psi_0 - 90 deg (:attr:`SimpleScan.law`). Boresight p at ``alpha_deg`` from s:
p = cos(alpha) s + sin(alpha) (cos(w) u + sin(w) v), u the unit vector towards the
ecliptic north pole orthogonal to s, v = s x u, w the spin phase (the ring basis of
:func:`beaminfer.geometry.scanning.ring_basis`). One circle per ring is sampled every
``sample_arcmin`` of arc on the sky (the paper's 5',
:mod:`beaminfer.geometry.circles`): the far-sidelobe signal changes on time scales of
hours, so the 60 circles of an hourly ring at 1 rpm see the same straylight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.config.scenario import ScanLaw
from beaminfer.constants import L2_DISTANCE_KM
from beaminfer.errors import ScenarioError
from beaminfer.geometry import circles
from beaminfer.geometry.scanning import antisolar_axes, precess

#: Default start of the observations (TDB): the start of Planck's first survey,
#: 2009 August 13; the paper names no date.
DEFAULT_START = "2009-08-13T00:00:00"

#: The law's precession phase minus this scan's (the law measures psi from the north
#: pole, this scan from the ecliptic, a quarter turn before).
PRECESSION_PHASE_OFFSET_DEG = -90.0


@dataclass(frozen=True)
class SimpleScan:
    """Scanning parameters of the straylight study; see the module notes for the law.

    Attributes
    ----------
    start : str
        Start of the first ring (TDB, ISO date).
    duration_days : float
        Length of the observations.
    ring_hours : float
        Pointing period between repointings of the spin axis.
    alpha_deg : float
        Angle between spin axis and boresight.
    sample_arcmin : float
        Boresight arc between samples.
    precession_deg, precession_period_days, precession_phase_deg : float
        Precession half-opening beta (0: none), period P and phase psi_0.
    l2_distance_km : float
        L2 distance beyond the Earth-Moon barycentre
        (:func:`beaminfer.geometry.ephemeris.l2_orbit_position_km`).
    """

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
    def law(self) -> ScanLaw:
        """The package's scanning law with this scan's parameters (``"antisolar"``)."""
        return ScanLaw(
            alpha_deg=self.alpha_deg,
            pointing_period_h=self.ring_hours,
            spin_axis_law="antisolar",
            precession_amplitude_deg=self.precession_deg,
            precession_period_days=self.precession_period_days,
            precession_phase_deg=self.precession_phase_deg + PRECESSION_PHASE_OFFSET_DEG,
        )

    @property
    def n_rings(self) -> int:
        """Number of rings (spin-axis positions): round(24 T / ring_hours)."""
        return int(round(self.duration_days * 24.0 / self.ring_hours))

    @property
    def n_per_ring(self) -> int:
        """Samples along the circle, one per ``sample_arcmin`` of arc (at least 8)."""
        return max(8, circles.samples_per_circle(np.deg2rad(self.alpha_deg), self.sample_arcmin))

    def ring_times(self):
        """Start time of each ring.

        Returns
        -------
        astropy.time.Time
            ``n_rings`` times (TDB), ``ring_hours`` apart from ``start``.
        """
        import astropy.units as u
        from astropy.time import Time

        try:
            t0 = Time(self.start, scale="tdb")
        except ValueError as exc:
            raise ScenarioError(f"straylight.start={self.start!r} is not a date: {exc}") from None
        return t0 + (np.arange(self.n_rings) * self.ring_hours) * u.hour

    def spin_axes(self, sun_direction) -> np.ndarray:
        """Spin axes of the rings from the Sun's directions (module notes).

        Parameters
        ----------
        sun_direction : array_like, shape (n, 3)
            Unit vectors to the Sun from the spacecraft at the starts of rings 0 .. n-1.

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        a = antisolar_axes(-np.asarray(sun_direction, dtype=float))
        t_days = np.arange(a.shape[0]) * self.ring_hours / 24.0
        return precess(a, self.law, t_days)

    def ring_bases(self, spin_axes) -> np.ndarray:
        """Per-ring bases (n, 3, 3): rows s, u (towards the ecliptic pole), v = s x u.

        :func:`beaminfer.geometry.circles.ring_bases`.
        """
        return circles.ring_bases(spin_axes)

    def frame_coefficients(self) -> np.ndarray:
        """Telescope axes along the circle on the ring basis: (3 axes x_T y_T z_T, n, 3 s u v).

        :func:`beaminfer.geometry.circles.frame_coefficients`:
        z_T = cos(a) s + sin(a) r, x_T = sin(a) s - cos(a) r, y_T = sin(w) u - cos(w) v,
        with r = cos(w) u + sin(w) v.
        """
        w = circles.spin_phases(self.n_per_ring)
        return circles.frame_coefficients(np.deg2rad(self.alpha_deg), w)

    def telescope_frames(self, spin_axes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_T, y_T, z_T), each (n_rings_block, n_per_ring, 3), for one circle per ring."""
        w = circles.spin_phases(self.n_per_ring)
        return circles.circle_frames(spin_axes, np.deg2rad(self.alpha_deg), w)
