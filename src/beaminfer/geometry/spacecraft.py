"""The spacecraft from a state table, and a planet from an observer table (docs/ephemeris.md).

A state table (:func:`beaminfer.formats.ephemeris_tables.read_state_table`: JPL Horizons
VECTORS, plain CSV or netCDF) is turned into beaminfer's frame, the barycentric J2000
mean ecliptic (:mod:`beaminfer.geometry.ephemeris`):

    r_bary(t_i) = M_frame r_file(t_i) + r_centre(t_i),

with M_frame the identity ("ecliptic"), the ICRS -> ecliptic matrix
("icrs"), or that matrix times R1(eps_76)^T ("horizons-ecliptic": Horizons's "Ecliptic of
J2000.0" is the ICRF rotated about x by the IAU 1976 obliquity eps_76 = 84381.448"),
and r_centre the barycentric position of the table's centre (astropy, the scenario's
ephemeris, at the table's own times: no interpolation). Between the rows the position is a
cubic Hermite spline of the positions and velocities, or, without velocities, a
not-a-knot cubic spline of the positions. The interpolation error of either is about
h^4 |d^4 r/dt^4| / 384: for an L2 orbit tabulated hourly it is below 1 m (the Earth-Moon
barycentre's monthly wobble and the Lissajous motion both have d^4r/dt^4 < 1e-14 km/s^4);
tested against the orbit itself between the rows to 1 km (tests/geometry/test_ephemeris_files.py).

An observer table (Horizons OBSERVER: astrometric RA/Dec and range of a planet seen from
the spacecraft) gives the planet's light-time-corrected direction directly; its unit
vectors and ranges are interpolated with not-a-knot cubic splines and renormalised.

Every path that needs the planet seen from the spacecraft (simulate, run, validate,
campaign through :func:`beaminfer.simulate.mission.build_geometry`; ``import`` through
:mod:`beaminfer.ingest.geometry`) builds its orbit with :func:`make_orbit` from an
:class:`OrbitChoice` and asks :func:`planet_seen` for the direction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from beaminfer.constants import L2_DISTANCE_KM, SECONDS_PER_DAY
from beaminfer.errors import EphemerisError
from beaminfer.formats.ephemeris_tables import ObserverTable, StateTable
from beaminfer.geometry.ephemeris import (
    L2_ORIGIN_BODY,
    BodyTable,
    Orbit,
    aberrate,
    apparent_direction,
    ephemeris_context,
    icrs_to_ecliptic_matrix,
    tabulate_body,
)

__all__ = [
    "OBLIQUITY_IAU76_ARCSEC",
    "ObservedPlanet",
    "OrbitChoice",
    "SampledOrbit",
    "TabulatedOrbit",
    "frame_matrix",
    "make_orbit",
    "observed_planet",
    "planet_seen",
    "tabulated_orbit",
]

#: The obliquity of Horizons's "Ecliptic of J2000.0" (IAU 1976), arcsec.
OBLIQUITY_IAU76_ARCSEC = 84381.448


def frame_matrix(frame: str) -> np.ndarray:
    """The rotation M taking vectors in ``frame`` to the J2000 mean ecliptic (astropy's).

    Parameters
    ----------
    frame : str
        "ecliptic" (identity), "icrs" (the ICRS -> ecliptic matrix), or
        "horizons-ecliptic" (ICRS -> ecliptic times R1(eps_76)^T, eps_76 = 84381.448").

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    if frame == "ecliptic":
        return np.eye(3)
    m = icrs_to_ecliptic_matrix()
    if frame == "icrs":
        return m
    if frame == "horizons-ecliptic":
        e = np.radians(OBLIQUITY_IAU76_ARCSEC / 3600.0)
        c, s = np.cos(e), np.sin(e)
        to_icrs = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        return m @ to_icrs
    raise EphemerisError(f"unknown frame {frame!r}")


def _centre_state(centre: str, jd_tdb: np.ndarray, ephemeris: str):
    """Barycentric ecliptic position (km) and velocity (km/s) of a table's centre."""
    if centre == "ssb":
        z = np.zeros((jd_tdb.size, 3))
        return z, z
    from astropy.coordinates import get_body_barycentric_posvel
    from astropy.time import Time

    rot = icrs_to_ecliptic_matrix()
    with ephemeris_context(ephemeris):
        pos, vel = get_body_barycentric_posvel(centre, Time(jd_tdb, format="jd", scale="tdb"))
    return (rot @ pos.xyz.to_value("km")).T, (rot @ vel.xyz.to_value("km/s")).T


@dataclass(frozen=True)
class TabulatedOrbit:
    """The spacecraft's orbit from a state table, interpolated (module docstring).

    Duck-types :class:`beaminfer.geometry.ephemeris.Orbit` (``position_km``,
    ``velocity_km_s``, ``antisolar_unit``).

    Attributes
    ----------
    jd_tdb : numpy.ndarray, shape (n,)
        TDB Julian dates of the rows.
    pos_km : numpy.ndarray, shape (n, 3)
        Barycentric ecliptic positions, km.
    vel_km_s : numpy.ndarray or None, shape (n, 3)
        Barycentric ecliptic velocities, km/s (None: the spline's derivative).
    sun : BodyTable
        The Sun, for the anti-solar direction.
    source, sha256 : str
        The file and its checksum (recorded in the outputs).
    """

    jd_tdb: np.ndarray
    pos_km: np.ndarray
    vel_km_s: np.ndarray | None
    sun: BodyTable
    source: str = ""
    sha256: str = ""

    @cached_property
    def spline(self):
        """The position spline in the Julian date (km)."""
        if self.vel_km_s is not None:
            return CubicHermiteSpline(
                self.jd_tdb, self.pos_km, self.vel_km_s * SECONDS_PER_DAY, axis=0
            )
        return CubicSpline(self.jd_tdb, self.pos_km, axis=0)

    @cached_property
    def _velocity_spline(self):
        return self.spline.derivative()

    @property
    def span(self) -> tuple[float, float]:
        """First and last TDB Julian date of the table."""
        return float(self.jd_tdb[0]), float(self.jd_tdb[-1])

    def require_span(self, jd_first: float, jd_last: float, what: str) -> None:
        """Raise EphemerisError unless the table covers [jd_first, jd_last]."""
        from astropy.time import Time

        lo, hi = self.span
        if jd_first < lo or jd_last > hi:

            def iso(jd):
                return Time(jd, format="jd", scale="tdb").isot[:19]

            raise EphemerisError(
                f"{self.source}: the spacecraft ephemeris covers {iso(lo)} to {iso(hi)} TDB; "
                f"{what} needs {iso(jd_first)} to {iso(jd_last)}"
            )

    def position_km(self, jd_tdb) -> np.ndarray:
        """Barycentric ecliptic position (km) at TDB Julian dates."""
        jd = np.asarray(jd_tdb, dtype=float)
        if jd.size:
            self.require_span(float(jd.min()), float(jd.max()), "a time asked for")
        return self.spline(jd)

    def velocity_km_s(self, jd_tdb) -> np.ndarray:
        """Barycentric ecliptic velocity (km/s) at TDB Julian dates."""
        return self._velocity_spline(np.asarray(jd_tdb, dtype=float)) / SECONDS_PER_DAY

    def antisolar_unit(self, jd_tdb) -> np.ndarray:
        """Unit vector from the Sun through the spacecraft."""
        rel = self.position_km(jd_tdb) - self.sun.position_km(jd_tdb)
        return rel / np.linalg.norm(rel, axis=-1, keepdims=True)


def tabulated_orbit(
    table: StateTable, sun: BodyTable, ephemeris: str = "builtin"
) -> TabulatedOrbit:
    """The spacecraft's :class:`TabulatedOrbit` from a state table.

    Parameters
    ----------
    table : StateTable
        The file's rows (:func:`beaminfer.formats.ephemeris_tables.read_state_table`).
    sun : BodyTable
        The Sun's table (anti-solar direction).
    ephemeris : str
        The planetary ephemeris that places the table's centre ("builtin", a DE name, a
        kernel path).

    Returns
    -------
    TabulatedOrbit
    """
    m = frame_matrix(table.frame)
    c_pos, c_vel = _centre_state(table.centre, table.jd_tdb, ephemeris)
    pos = table.pos_km @ m.T + c_pos
    vel = table.vel_km_s @ m.T + c_vel if table.vel_km_s is not None else None
    return TabulatedOrbit(table.jd_tdb, pos, vel, sun, table.source, table.sha256)


@dataclass(frozen=True)
class ObservedPlanet:
    """A planet's direction and range from the spacecraft, from an observer table.

    Attributes
    ----------
    name : str
        The planet.
    jd_tdb : numpy.ndarray, shape (n,)
        TDB Julian dates.
    unit : numpy.ndarray, shape (n, 3)
        Astrometric unit directions (ecliptic): light-time corrected, no aberration.
    distance_km : numpy.ndarray, shape (n,)
        Ranges, km.
    source, sha256 : str
        The file and its checksum.
    """

    name: str
    jd_tdb: np.ndarray
    unit: np.ndarray
    distance_km: np.ndarray
    source: str = ""
    sha256: str = ""

    @cached_property
    def _splines(self):
        return CubicSpline(self.jd_tdb, self.unit, axis=0), CubicSpline(
            self.jd_tdb, self.distance_km
        )

    def direction(self, jd_tdb, velocity_km_s=None) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction (ecliptic) and range (km) at TDB Julian dates.

        Parameters
        ----------
        jd_tdb : array_like
            Times, within the table.
        velocity_km_s : array_like, shape (..., 3), optional
            The spacecraft's barycentric velocity: when given, first-order aberration
            (:func:`~beaminfer.geometry.ephemeris.aberrate`) is applied.
        """
        jd = np.asarray(jd_tdb, dtype=float)
        if jd.size and (jd.min() < self.jd_tdb[0] or jd.max() > self.jd_tdb[-1]):
            raise EphemerisError(
                f"{self.source}: the {self.name} observer table does not cover the times asked"
            )
        su, sd = self._splines
        u = su(jd)
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        if velocity_km_s is not None:
            u = aberrate(u, velocity_km_s)
        return u, sd(jd)


def observed_planet(table: ObserverTable) -> ObservedPlanet:
    """The :class:`ObservedPlanet` of an observer table (RA/Dec ICRF -> ecliptic)."""
    ra, dec = np.radians(table.ra_deg), np.radians(table.dec_deg)
    icrs = np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)
    unit = icrs @ icrs_to_ecliptic_matrix().T
    return ObservedPlanet(
        table.target, table.jd_tdb, unit, table.distance_km, table.source, table.sha256
    )


@dataclass(frozen=True)
class SampledOrbit:
    """Spacecraft positions given per sample (a TOD file's own), linear in time.

    Attributes
    ----------
    jd_tdb : numpy.ndarray, shape (n,)
        Increasing TDB Julian dates.
    pos_km : numpy.ndarray, shape (n, 3)
        Barycentric ecliptic positions, km.
    """

    jd_tdb: np.ndarray
    pos_km: np.ndarray

    def position_km(self, jd_tdb) -> np.ndarray:
        """Position (km) at TDB Julian dates, linear between the samples."""
        jd = np.asarray(jd_tdb, dtype=float)
        return np.stack([np.interp(jd, self.jd_tdb, self.pos_km[:, k]) for k in range(3)], -1)

    def velocity_km_s(self, jd_tdb) -> np.ndarray:
        """Velocity (km/s): the slope of the sampled positions around each time."""
        jd = np.asarray(jd_tdb, dtype=float)
        if self.jd_tdb.size < 2:
            return np.zeros((*jd.shape, 3))
        i = np.clip(np.searchsorted(self.jd_tdb, jd) - 1, 0, self.jd_tdb.size - 2)
        dt = (self.jd_tdb[i + 1] - self.jd_tdb[i]) * SECONDS_PER_DAY
        return (self.pos_km[i + 1] - self.pos_km[i]) / dt[..., None]


@dataclass(frozen=True)
class OrbitChoice:
    """Where the spacecraft is, in order of precedence.

    Attributes
    ----------
    positions : tuple of numpy.ndarray, optional
        (TDB Julian dates, barycentric ecliptic positions in km): a TOD file's own
        positions (:class:`SampledOrbit`).
    table : StateTable, optional
        A spacecraft state table (``mission.spacecraft_ephemeris``, ``beaminfer import
        --spacecraft-ephemeris``; :class:`TabulatedOrbit`).
    l2_distance_km, amplitude_y_km, amplitude_z_km, period_days : float
        Otherwise beaminfer's L2 model (:class:`beaminfer.geometry.ephemeris.Orbit`), on a
        Lissajous of these amplitudes and period when they are non-zero.
    """

    positions: tuple | None = field(default=None, repr=False)
    table: StateTable | None = field(default=None, repr=False)
    l2_distance_km: float = L2_DISTANCE_KM
    amplitude_y_km: float = 0.0
    amplitude_z_km: float = 0.0
    period_days: float = 180.0

    @property
    def kind(self) -> str:
        """The choice: "file positions", "ephemeris file" or "l2 model"."""
        if self.positions is not None:
            return "file positions"
        return "ephemeris file" if self.table is not None else "l2 model"


def make_orbit(
    choice: OrbitChoice,
    jd_start: float,
    jd_end: float,
    ephemeris: str = "builtin",
    *,
    sun: BodyTable | None = None,
):
    """The spacecraft's orbit of an :class:`OrbitChoice` over [jd_start, jd_end] (TDB JD).

    Parameters
    ----------
    choice : OrbitChoice
        Sampled positions, a state table, or the L2 model.
    jd_start, jd_end : float
        The span served. The L2 model's Lissajous phase is 0 and its Sun and Earth-Moon
        barycentre tables start at ``jd_start`` (the simulator's mission start).
    ephemeris : str
        The planetary ephemeris ("builtin", a DE name, a kernel path).
    sun : BodyTable, optional
        The Sun's table, when the caller has it.

    Returns
    -------
    SampledOrbit, TabulatedOrbit or Orbit

    Raises
    ------
    EphemerisError
        A state table that does not cover [jd_start, jd_end].
    """
    if choice.positions is not None:
        jd, pos = choice.positions
        return SampledOrbit(np.asarray(jd, dtype=float), np.asarray(pos, dtype=float))
    sun = sun if sun is not None else tabulate_body("sun", jd_start, jd_end, ephemeris)
    if choice.table is not None:
        return tabulated_orbit(choice.table, sun, ephemeris)
    return Orbit(
        sun,
        tabulate_body(L2_ORIGIN_BODY, jd_start, jd_end, ephemeris),
        l2_distance_km=choice.l2_distance_km,
        amplitude_y_km=choice.amplitude_y_km,
        amplitude_z_km=choice.amplitude_z_km,
        period_days=choice.period_days,
        jd_ref=jd_start,
    )


def planet_seen(
    body: BodyTable | ObservedPlanet,
    orbit,
    jd_tdb,
    *,
    light_time: bool = True,
    aberration: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The planet's direction (ecliptic unit vectors) and distance (km) from the spacecraft.

    The one place every caller gets the planet from: a planet table
    (:class:`~beaminfer.geometry.ephemeris.BodyTable`) seen from ``orbit``
    (:func:`~beaminfer.geometry.ephemeris.apparent_direction`: light time, aberration by
    the spacecraft's velocity), or an observer table's direction (:class:`ObservedPlanet`,
    already light-time corrected), aberrated by ``orbit``'s velocity when ``aberration``.

    Parameters
    ----------
    body : BodyTable or ObservedPlanet
        The planet.
    orbit : Orbit, TabulatedOrbit or SampledOrbit
        The spacecraft (:func:`make_orbit`).
    jd_tdb : array_like
        TDB Julian dates.
    light_time, aberration : bool
        The corrections (an observer table is light-time corrected whatever ``light_time``).

    Returns
    -------
    unit : numpy.ndarray, shape (..., 3)
    distance_km : numpy.ndarray, shape (...)
    """
    jd = np.asarray(jd_tdb, dtype=float)
    if isinstance(body, ObservedPlanet):
        return body.direction(jd, orbit.velocity_km_s(jd) if aberration else None)
    return apparent_direction(body, orbit, jd, light_time=light_time, aberration=aberration)
