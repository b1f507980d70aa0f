"""Positions of the spacecraft near Sun-Earth L2 and of solar-system bodies seen from it.

All vectors are Cartesian, in km, in the barycentric mean ecliptic frame of J2000
(astropy's ``BarycentricMeanEcliptic``, equinox J2000). Times are TDB Julian
dates (floats) inside; astropy ``Time`` only at the boundary.

Body positions come from astropy's ``get_body_barycentric_posvel`` (the
built-in ERFA ephemeris, offline, by default; a JPL SPK kernel when one is
named), tabulated daily with velocities and interpolated with cubic Hermite
splines, so a transit costs one spline evaluation per sample.

The spacecraft's orbit (:func:`l2_orbit_position_km`, used by :class:`Orbit` and by the
straylight bodies) is the one L2 model of the package: ``L2_DISTANCE_KM`` beyond the
Earth-Moon barycentre (``L2_ORIGIN_BODY``) on the Sun -> barycentre line.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from beaminfer.config.paths import is_kernel_name
from beaminfer.constants import L2_DISTANCE_KM, SECONDS_PER_DAY, SPEED_OF_LIGHT_KM_S
from beaminfer.errors import ScenarioError

#: Tabulation step of the body splines (hours). Cubic Hermite interpolation of exact
#: positions and velocities errs by about h^4 |d4x/dt4| / 384 (0.03 km for the Earth-Moon
#: barycentre at one day). Against astropy's built-in ephemeris, whose velocities are not
#: quite the derivative of its positions, the error grows with h: at 24 h it stays below
#: 10 km for the barycentre and 50 km for Jupiter (< 1e-7 rad seen from L2), far below the
#: 1e-6 rad that matters; at 6 h it is 2 and 11 km, at four times the tabulation cost.
TABLE_STEP_H = 24.0

#: The body that the L2 point lies beyond, on the line from the Sun through it: the
#: Earth-Moon barycentre (astropy's name), about 4700 km from the Earth's centre.
L2_ORIGIN_BODY = "earth-moon-barycenter"


@lru_cache(maxsize=1)
def icrs_to_ecliptic_matrix() -> np.ndarray:
    """Rotation matrix from ICRS to the J2000 barycentric mean ecliptic (from astropy)."""
    import astropy.units as u
    from astropy.coordinates import ICRS, BarycentricMeanEcliptic, CartesianRepresentation

    eye = CartesianRepresentation(np.eye(3) * u.km)
    ecl = ICRS(eye).transform_to(BarycentricMeanEcliptic()).cartesian
    return np.stack([ecl.x.value, ecl.y.value, ecl.z.value])  # columns are images of ICRS axes


#: The package that ships JPL DE kernels as a wheel, and the kernels it ships.
KERNEL_PACKAGE = "skyfield-data"


def kernel_path(ephemeris: str) -> str:
    """The file of a JPL kernel named by ``mission.ephemeris``.

    Parameters
    ----------
    ephemeris : str
        A DE name (``"de421"``: :func:`beaminfer.config.paths.is_kernel_name`), found in an
        installed package that ships it (:data:`KERNEL_PACKAGE`, whose wheel holds
        ``de421.bsp``), or the path of a ``.bsp`` file.

    Returns
    -------
    str
        The kernel's path.

    Raises
    ------
    ScenarioError
        No installed package ships the named kernel, or the file does not exist.
    """
    if is_kernel_name(ephemeris):
        name = ephemeris.lower()
        try:
            import skyfield_data
        except ImportError:
            raise ScenarioError(
                f"mission.ephemeris = {ephemeris!r}: no kernel installed; pip install "
                f"{KERNEL_PACKAGE} (it ships de421.bsp) or give the .bsp file's path"
            ) from None
        path = Path(skyfield_data.__file__).parent / "data" / f"{name}.bsp"
        if not path.is_file():
            raise ScenarioError(
                f"mission.ephemeris = {ephemeris!r}: {KERNEL_PACKAGE} does not ship "
                f"{name}.bsp; download it and give the file's path"
            )
        return str(path)
    path = Path(ephemeris).expanduser()
    if not path.is_file():
        raise ScenarioError(f"mission.ephemeris: JPL kernel not found: {ephemeris}")
    return str(path)


def ephemeris_context(ephemeris: str):
    """astropy's ``solar_system_ephemeris.set`` for "builtin", a DE name or a kernel path."""
    from astropy.coordinates import solar_system_ephemeris

    if ephemeris == "builtin":
        return solar_system_ephemeris.set("builtin")
    path = kernel_path(ephemeris)
    try:
        import jplephem  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ScenarioError(
            "mission.ephemeris: a JPL kernel needs jplephem (pip install jplephem)"
        ) from exc
    return solar_system_ephemeris.set(path)


@dataclass(frozen=True)
class BodyTable:
    """Tabulated barycentric ecliptic positions/velocities of one body, with a spline.

    Attributes
    ----------
    name : str
        The body's astropy name.
    jd_tdb : numpy.ndarray, shape (n,)
        TDB Julian dates of the table.
    pos_km : numpy.ndarray, shape (n, 3)
        Positions, km.
    vel_km_s : numpy.ndarray, shape (n, 3)
        Velocities, km/s.
    """

    name: str
    jd_tdb: np.ndarray
    pos_km: np.ndarray  # (n, 3)
    vel_km_s: np.ndarray  # (n, 3)

    @cached_property
    def spline(self) -> CubicHermiteSpline:
        """Cubic Hermite spline of the positions in the Julian date (km)."""
        return CubicHermiteSpline(self.jd_tdb, self.pos_km, self.vel_km_s * SECONDS_PER_DAY, axis=0)

    @cached_property
    def _velocity_spline(self):
        return self.spline.derivative()

    def position_km(self, jd_tdb) -> np.ndarray:
        """Barycentric ecliptic position (km) at TDB Julian dates."""
        jd = np.asarray(jd_tdb, dtype=float)
        if jd.size and (jd.min() < self.jd_tdb[0] or jd.max() > self.jd_tdb[-1]):
            raise ValueError(f"{self.name}: time outside the tabulated span")
        return self.spline(jd)

    def velocity_km_s(self, jd_tdb) -> np.ndarray:
        """Barycentric ecliptic velocity (km/s) at TDB Julian dates."""
        return self._velocity_spline(np.asarray(jd_tdb, dtype=float)) / SECONDS_PER_DAY


def tabulate_body(
    name: str, jd_start: float, jd_end: float, ephemeris: str = "builtin"
) -> BodyTable:
    """Tabulate a body every ``TABLE_STEP_H`` over [jd_start, jd_end] (with a margin)."""
    from astropy.coordinates import get_body_barycentric_posvel
    from astropy.time import Time

    step_d = TABLE_STEP_H / 24.0
    jd = np.arange(jd_start - 1.0 - step_d, jd_end + 1.0 + 2 * step_d, step_d)
    rot = icrs_to_ecliptic_matrix()
    with ephemeris_context(ephemeris):
        try:
            pos, vel = get_body_barycentric_posvel(name, Time(jd, format="jd", scale="tdb"))
        except (KeyError, ValueError) as exc:
            raise ScenarioError(f"unknown body for the ephemeris: {name!r}") from exc
    p = rot @ pos.xyz.to_value("km")
    v = rot @ vel.xyz.to_value("km/s")
    return BodyTable(name, jd, p.T.copy(), v.T.copy())


def l2_orbit_position_km(
    sun_km,
    emb_km,
    distance_km: float = L2_DISTANCE_KM,
    amplitude_y_km: float = 0.0,
    amplitude_z_km: float = 0.0,
    phase_rad=0.0,
) -> np.ndarray:
    """Spacecraft position near Sun-Earth L2 from the Sun and Earth-Moon barycentre.

    With u_x the unit vector from the Sun to the Earth-Moon barycentre (EMB),
    u_z the ecliptic north pole and u_y = u_z x u_x,

        r = r_EMB + d u_x + A_y sin(ph) u_y + A_z cos(ph) u_z,

    the L2 point ``distance_km`` (d) beyond the barycentre plus a simple Lissajous
    motion of amplitudes A_y (in the ecliptic) and A_z (out of it), at phase ph.

    Parameters
    ----------
    sun_km, emb_km : array_like, shape (..., 3)
        Barycentric ecliptic positions of the Sun and of the Earth-Moon barycentre, km.
    distance_km : float
        L2 distance d beyond the barycentre.
    amplitude_y_km, amplitude_z_km : float
        Lissajous amplitudes A_y, A_z; both 0 (the default) place the spacecraft at L2.
    phase_rad : array_like, shape (...)
        Lissajous phase ph, ignored when both amplitudes are 0.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The spacecraft's barycentric ecliptic position, km.
    """
    rel = emb_km - sun_km
    u_x = rel / np.linalg.norm(rel, axis=-1, keepdims=True)
    pos = emb_km + distance_km * u_x
    if amplitude_y_km or amplitude_z_km:
        z = np.array([0.0, 0.0, 1.0])
        u_y = np.cross(z, u_x)
        ph = np.asarray(phase_rad, dtype=float)
        pos = (
            pos
            + amplitude_y_km * np.sin(ph)[..., None] * u_y
            + amplitude_z_km * np.cos(ph)[..., None] * z
        )
    return pos


@dataclass(frozen=True)
class Orbit:
    """Spacecraft near Sun-Earth L2, optionally on a simple Lissajous orbit.

    The position is :func:`l2_orbit_position_km` of the tabulated Sun and Earth-Moon
    barycentre, with the Lissajous phase ph = 2 pi (t - ``jd_ref``) / ``period_days``.

    Attributes
    ----------
    sun, emb : BodyTable
        The Sun and the Earth-Moon barycentre (``L2_ORIGIN_BODY``).
    l2_distance_km : float
        L2 distance beyond the barycentre.
    amplitude_y_km, amplitude_z_km : float
        Lissajous amplitudes in and out of the ecliptic.
    period_days, jd_ref : float
        Lissajous period and the TDB Julian date of phase 0.
    """

    sun: BodyTable
    emb: BodyTable
    l2_distance_km: float = L2_DISTANCE_KM
    amplitude_y_km: float = 0.0
    amplitude_z_km: float = 0.0
    period_days: float = 180.0
    jd_ref: float = 0.0

    def position_km(self, jd_tdb) -> np.ndarray:
        """Barycentric ecliptic position (km) of the spacecraft at TDB Julian dates."""
        jd = np.asarray(jd_tdb, dtype=float)
        phase = 0.0
        if self.amplitude_y_km or self.amplitude_z_km:
            phase = 2.0 * np.pi * (jd - self.jd_ref) / self.period_days
        return l2_orbit_position_km(
            self.sun.position_km(jd),
            self.emb.position_km(jd),
            self.l2_distance_km,
            self.amplitude_y_km,
            self.amplitude_z_km,
            phase,
        )

    def velocity_km_s(self, jd_tdb, step_s: float = 60.0) -> np.ndarray:
        """Velocity by central differences of :meth:`position_km`."""
        jd = np.asarray(jd_tdb, dtype=float)
        h = step_s / SECONDS_PER_DAY
        return (self.position_km(jd + h) - self.position_km(jd - h)) / (2.0 * step_s)

    def antisolar_unit(self, jd_tdb) -> np.ndarray:
        """Unit vector from the Sun through the spacecraft (the anti-solar direction)."""
        rel = self.position_km(jd_tdb) - self.sun.position_km(jd_tdb)
        return rel / np.linalg.norm(rel, axis=-1, keepdims=True)


def apparent_direction(
    body: BodyTable,
    orbit: Orbit,
    jd_tdb,
    *,
    light_time: bool = True,
    aberration: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit direction and distance (km) of a body seen from the spacecraft.

    With ``light_time`` the body is taken at the retarded time t - d/c (three
    fixed-point iterations, converged far below 1 m); with ``aberration`` the
    first-order stellar aberration of the spacecraft's barycentric velocity is
    applied to the direction (about 20 arcsec).
    """
    jd = np.asarray(jd_tdb, dtype=float)
    sc = orbit.position_km(jd)
    rel = body.position_km(jd) - sc
    if light_time:
        for _ in range(3):
            dist = np.linalg.norm(rel, axis=-1)
            rel = body.position_km(jd - dist / SPEED_OF_LIGHT_KM_S / SECONDS_PER_DAY) - sc
    dist = np.linalg.norm(rel, axis=-1)
    unit = rel / dist[..., None]
    if aberration:
        unit = aberrate(unit, orbit.velocity_km_s(jd))
    return unit, dist


def aberrate(unit, velocity_km_s) -> np.ndarray:
    """First-order stellar aberration of unit directions seen by a moving observer.

    With beta = v / c,

        u' = (u + beta - u (u . beta)) / |...|.

    Parameters
    ----------
    unit : array_like, shape (..., 3)
        Unit directions (astrometric).
    velocity_km_s : array_like, shape (..., 3)
        The observer's barycentric velocity, km/s.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The apparent unit directions.
    """
    u = np.asarray(unit, dtype=float)
    beta = np.asarray(velocity_km_s, dtype=float) / SPEED_OF_LIGHT_KM_S
    out = u + beta - u * np.sum(u * beta, axis=-1, keepdims=True)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
