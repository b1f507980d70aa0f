"""Sun, Earth and Moon seen from the spacecraft: directions, distances, solid angles.

Frame: the barycentric mean ecliptic and equinox of J2000 (astropy's
``BarycentricMeanEcliptic(equinox="J2000")``), Cartesian km, the frame of the
package's geometry. Positions come from astropy's built-in ephemeris (ERFA
epv00 for the Earth and Sun, moon98 for the Moon), which needs no download.
Directions are geometric (no light time) unless ``light_time=True``; light time
moves the Sun by < 0.1 arcsec and the Moon by about 1 arcsec. Aberration from the
spacecraft velocity (about 20 arcsec) is not applied: the far sidelobes vary on
degree scales. The spacecraft sits at L2 on the simulator's orbit model
(:func:`beaminfer.geometry.ephemeris.l2_orbit_position_km`: beyond the Earth-Moon
barycentre), evaluated on the ephemeris directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.constants import L2_DISTANCE_KM, SPEED_OF_LIGHT_KM_S
from beaminfer.errors import ScenarioError
from beaminfer.geometry.ephemeris import (
    L2_ORIGIN_BODY,
    icrs_to_ecliptic_matrix,
    l2_orbit_position_km,
)


@dataclass(frozen=True)
class Body:
    """A straylight source: a uniform disc of ``radius_km`` at ``temperature_k``."""

    name: str
    radius_km: float
    temperature_k: float

    def __post_init__(self):
        if not (self.radius_km > 0.0):
            raise ScenarioError(f"body {self.name!r}: radius_km={self.radius_km} must be > 0")
        if not (self.temperature_k >= 0.0 and np.isfinite(self.temperature_k)):
            raise ScenarioError(
                f"body {self.name!r}: temperature_k={self.temperature_k} must be >= 0"
            )


#: Mean radii (IAU 2015: Sun nominal 695700 km, Earth mean 6371.0 km, Moon 1737.4 km)
#: and the paper's 30 GHz thermal temperatures (Sect. 2.3.2: 6000, 300, 250 K).
BODY_RADII_KM = {"sun": 695700.0, "earth": 6371.0, "moon": 1737.4}
BODY_TEMPERATURES_K = {"sun": 6000.0, "earth": 300.0, "moon": 250.0}


def default_bodies(**temperatures_k: float) -> tuple[Body, ...]:
    """Sun, Earth and Moon with the paper's temperatures, overridable by name."""
    unknown = set(temperatures_k) - set(BODY_RADII_KM)
    if unknown:
        raise ScenarioError(f"unknown body {sorted(unknown)[0]!r}: choose from sun, earth, moon")
    return tuple(
        Body(n, BODY_RADII_KM[n], float(temperatures_k.get(n, BODY_TEMPERATURES_K[n])))
        for n in BODY_RADII_KM
    )


def _barycentric_km(key: str, times) -> np.ndarray:
    import astropy.units as u
    from astropy.coordinates import get_body_barycentric

    pos = get_body_barycentric(key, times, ephemeris="builtin")
    xyz = np.atleast_2d(pos.xyz.to_value(u.km).T)
    return xyz @ icrs_to_ecliptic_matrix().T


def barycentric_position_km(body: str, times) -> np.ndarray:
    """Barycentric position of a straylight body.

    Parameters
    ----------
    body : str
        'sun', 'earth' or 'moon' (any case).
    times : astropy.time.Time
        N times.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Positions in km, barycentric mean ecliptic of J2000.
    """
    key = str(body).lower()
    if key not in BODY_RADII_KM:
        raise ScenarioError(f"unknown body {body!r}: choose from sun, earth, moon")
    return _barycentric_km(key, times)


def l2_position_km(times, distance_km: float = L2_DISTANCE_KM) -> np.ndarray:
    """A spacecraft at L2, on the simulator's orbit model.

    r = r_EMB + d unit(r_EMB - r_Sun): ``distance_km`` (d) beyond the Earth-Moon
    barycentre on the Sun -> barycentre line
    (:func:`beaminfer.geometry.ephemeris.l2_orbit_position_km`), with the Sun and the
    barycentre from astropy's built-in ephemeris at ``times``.

    Parameters
    ----------
    times : astropy.time.Time
        N times.
    distance_km : float
        L2 distance beyond the barycentre.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Barycentric ecliptic positions, km.
    """
    sun = _barycentric_km("sun", times)
    emb = _barycentric_km(L2_ORIGIN_BODY, times)
    return l2_orbit_position_km(sun, emb, distance_km)


def disc_solid_angle_sr(radius_km, distance_km) -> np.ndarray:
    """Solid angle of a sphere of ``radius_km`` at ``distance_km``: 2 pi (1 - cos rho)."""
    s2 = (np.asarray(radius_km, dtype=float) / np.asarray(distance_km, dtype=float)) ** 2
    if np.any(s2 >= 1.0):
        raise ScenarioError("the spacecraft is inside a body (distance <= radius)")
    # 1 - sqrt(1 - s2) written without cancellation
    return 2.0 * np.pi * s2 / (1.0 + np.sqrt(1.0 - s2))


@dataclass(frozen=True)
class BodyView:
    """A body seen from the spacecraft at N times."""

    body: Body
    direction: np.ndarray  # (N, 3) unit vectors, ecliptic J2000
    distance_km: np.ndarray  # (N,)
    solid_angle_sr: np.ndarray  # (N,)


def view_bodies(
    spacecraft_km, times, bodies=None, *, light_time: bool = False
) -> dict[str, BodyView]:
    """Directions, distances and solid angles of ``bodies`` from the spacecraft.

    Parameters
    ----------
    spacecraft_km : (N, 3) barycentric spacecraft positions, ecliptic J2000, km.
    times : astropy Time of N elements (any scale; converted to TDB).
    bodies : iterable of :class:`Body`; default Sun, Earth and Moon.
    light_time : evaluate each body at t - d/c (two iterations).
    """
    sc = np.atleast_2d(np.asarray(spacecraft_km, dtype=float))
    if sc.shape[-1] != 3 or sc.shape[0] != np.size(times):
        raise ScenarioError(
            f"spacecraft_km has shape {sc.shape}, expected ({np.size(times)}, 3) for the times"
        )
    from astropy.time import TimeDelta

    out = {}
    for body in default_bodies() if bodies is None else bodies:
        rel = barycentric_position_km(body.name, times) - sc
        if light_time:
            for _ in range(2):
                dt = TimeDelta(np.linalg.norm(rel, axis=1) / SPEED_OF_LIGHT_KM_S, format="sec")
                rel = barycentric_position_km(body.name, times - dt) - sc
        d = np.linalg.norm(rel, axis=1)
        out[body.name] = BodyView(body, rel / d[:, None], d, disc_solid_angle_sr(body.radius_km, d))
    return out
