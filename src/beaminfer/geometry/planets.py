"""A planet's north pole (IAU 2015) and the latitude it is seen from.

The sub-observer (here sub-spacecraft) planetocentric latitude B of a planet whose
north pole is the unit vector n, seen along the unit vector g from the spacecraft to
the planet, is

    sin B = -n . g,

the elevation of the spacecraft above the planet's equatorial plane. It sets the
projected polar radius of the oblate disc (:mod:`beaminfer.instrument.planet_disc`)
and, for Saturn, the opening angle of the rings (their plane is the equator).
"""

from __future__ import annotations

import numpy as np

from beaminfer.constants import POLES
from beaminfer.errors import ScenarioError

#: TDB Julian date of J2000.0.
JD_J2000 = 2451545.0
DAYS_PER_CENTURY = 36525.0


def pole_radec_deg(planet: str, jd_tdb) -> tuple[np.ndarray, np.ndarray]:
    """Right ascension and declination (ICRF, deg) of a planet's north pole.

    Parameters
    ----------
    planet : str
        A planet of :data:`beaminfer.constants.POLES`.
    jd_tdb : float or array_like
        TDB Julian dates.

    Returns
    -------
    tuple of numpy.ndarray
        (alpha_0, delta_0) in degrees (Archinal et al. 2018, Table 2).
    """
    key = str(planet).lower()
    if key not in POLES:
        raise ScenarioError(f"no pole orientation for {planet!r} (known: {sorted(POLES)})")
    m = POLES[key]
    t = (np.asarray(jd_tdb, dtype=float) - JD_J2000) / DAYS_PER_CENTURY
    ra = m.alpha0_deg + m.alpha_rate_deg_cy * t
    dec = m.delta0_deg + m.delta_rate_deg_cy * t
    for a_ra, a_dec, th0, th_dot in m.periodic:
        th = np.radians(th0 + th_dot * t)
        ra = ra + a_ra * np.sin(th)
        dec = dec + a_dec * np.cos(th)
    return ra, dec


def pole_unit_ecliptic(planet: str, jd_tdb) -> np.ndarray:
    """The planet's north pole as a unit vector in the J2000 mean ecliptic frame.

    Parameters
    ----------
    planet : str
        The planet.
    jd_tdb : float or array_like
        TDB Julian dates.

    Returns
    -------
    numpy.ndarray
        Shape ``jd_tdb.shape + (3,)``: the frame of :mod:`beaminfer.geometry.ephemeris`.
    """
    from beaminfer.geometry.ephemeris import icrs_to_ecliptic_matrix

    ra, dec = np.radians(pole_radec_deg(planet, jd_tdb))
    icrs = np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)
    return icrs @ icrs_to_ecliptic_matrix().T


def sub_observer_latitude_rad(planet: str, jd_tdb, direction) -> np.ndarray:
    """Planetocentric latitude B of the observer seen from the planet (rad).

    Parameters
    ----------
    planet : str
        The planet.
    jd_tdb : float or array_like
        TDB Julian dates (of the planet's pole).
    direction : array_like, shape (..., 3)
        Unit vectors from the observer to the planet (ecliptic frame, as
        ``MissionGeometry.planet_direction`` returns them).

    Returns
    -------
    numpy.ndarray
        B = asin(-n . g), in [-pi/2, pi/2].
    """
    g = np.asarray(direction, dtype=float)
    g = g / np.linalg.norm(g, axis=-1, keepdims=True)
    n = pole_unit_ecliptic(planet, jd_tdb)
    return np.arcsin(np.clip(-np.sum(n * g, axis=-1), -1.0, 1.0))
