"""What the mission will see: a planet's track from the spacecraft and each detector's transits.

``beaminfer ephemeris`` (docs/ephemeris.md) writes these two tables for a scenario: the
first thing to check against a mission's own records.

The track (:func:`planet_track`) is the planet's apparent direction from the scenario's
spacecraft (:meth:`beaminfer.simulate.mission.MissionGeometry.planet_direction`: the L2
model, the Lissajous orbit or ``mission.spacecraft_ephemeris``; light time and
aberration as the scenario says), in ICRS right ascension and declination and in J2000
mean ecliptic longitude and latitude, its light-time-corrected distance, and its angle
theta from the spin axis of the pointing period in progress.

A detector whose beam centre has direction cosine x* on x_T sees the planet cross its
beam when sin(alpha - theta) = x* (alpha the boresight's angle from the spin axis,
:func:`beaminfer.simulate.transits.find_transits`). :func:`predict_transits` evaluates
sin(alpha - theta) - x* at the middle of every pointing period of a transit (the rings
that bring the planet into the patch) and puts the transit time where it changes sign,
linearly between the two rings' middles: the predicted time is good to a fraction of a
pointing period (the planet moves across the scan by the spin-axis step per period).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.geometry.ephemeris import icrs_to_ecliptic_matrix
from beaminfer.simulate.mission import MissionGeometry
from beaminfer.simulate.transits import find_transits, ring_mid_jd

__all__ = ["PredictedTransit", "planet_track", "predict_transits", "ring_at"]


def ring_at(geom: MissionGeometry, jd_tdb) -> np.ndarray:
    """Index (into ``geom.rings``) of the pointing period in progress at TDB Julian dates."""
    i = np.searchsorted(geom.rings.jd_start, np.asarray(jd_tdb, dtype=float), side="right") - 1
    return np.clip(i, 0, len(geom.rings) - 1)


def _lon_lat_deg(unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lon = np.degrees(np.arctan2(unit[..., 1], unit[..., 0])) % 360.0
    lat = np.degrees(np.arcsin(np.clip(unit[..., 2], -1.0, 1.0)))
    return lon, lat


def planet_track(geom: MissionGeometry, planet: str, jd_tdb) -> dict[str, np.ndarray]:
    """The planet seen from the spacecraft at TDB Julian dates (module docstring).

    Parameters
    ----------
    geom : MissionGeometry
        The scenario's geometry (:func:`beaminfer.simulate.mission.build_geometry`).
    planet : str
        One of ``geom.bodies`` (or ``geom.observed``).
    jd_tdb : array_like
        Times within the mission.

    Returns
    -------
    dict of numpy.ndarray
        ``ra_deg``, ``dec_deg`` (ICRS), ``ecl_lon_deg``, ``ecl_lat_deg`` (J2000 mean
        ecliptic), ``distance_km``, ``spin_axis_angle_deg`` (theta) and ``ring`` (the
        pointing period's number since the mission start).
    """
    jd = np.asarray(jd_tdb, dtype=float)
    g, dist = geom.planet_direction(planet, jd)
    icrs = g @ icrs_to_ecliptic_matrix()  # rows: ecliptic -> ICRS is the transpose
    ra, dec = _lon_lat_deg(icrs / np.linalg.norm(icrs, axis=-1, keepdims=True))
    lon, lat = _lon_lat_deg(g)
    i = ring_at(geom, jd)
    cos_t = np.clip(np.sum(g * geom.rings.s[i], axis=-1), -1.0, 1.0)
    return {
        "ra_deg": ra,
        "dec_deg": dec,
        "ecl_lon_deg": lon,
        "ecl_lat_deg": lat,
        "distance_km": dist,
        "spin_axis_angle_deg": np.degrees(np.arccos(cos_t)),
        "ring": geom.rings.index[i],
    }


@dataclass(frozen=True)
class PredictedTransit:
    """One predicted crossing of a detector's beam centre by a planet.

    Attributes
    ----------
    detector, planet : str
        Who sees what.
    number : int
        The transit's number for this detector (1 = first), as ``targets.transits``.
    jd_tdb : float
        The predicted time of the crossing (TDB Julian date).
    ring : int
        The pointing period in progress then.
    first_ring, last_ring : int
        The pointing periods that bring the planet into the patch.
    crosses : bool
        False when the planet only grazes the beam centre's scan circle (no sign change:
        the time is that of the closest ring).
    """

    detector: str
    planet: str
    number: int
    jd_tdb: float
    ring: int
    first_ring: int
    last_ring: int
    crosses: bool


def predict_transits(
    geom: MissionGeometry,
    planet: str,
    detector: str,
    x_star: float,
    half_width_deg: float,
) -> list[PredictedTransit]:
    """The predicted transits of ``planet`` across a detector's beam centre (module docstring).

    Parameters
    ----------
    geom : MissionGeometry
        The scenario's geometry.
    planet : str
        The planet.
    detector : str
        The detector's name (recorded).
    x_star : float
        The beam centre's direction cosine on x_T.
    half_width_deg : float
        The patch half-width that delimits a transit's rings
        (``scanning.patch_half_width_deg``).

    Returns
    -------
    list of PredictedTransit
        In time order.
    """
    out = []
    n = len(geom.rings)
    groups = find_transits(geom, planet, x_star, math.radians(half_width_deg))
    for number, ids in enumerate(groups, start=1):
        lo, hi = max(int(ids[0]) - 1, 0), min(int(ids[-1]) + 1, n - 1)
        rings = np.arange(lo, hi + 1)
        jd = ring_mid_jd(geom, rings)
        g, _ = geom.planet_direction(planet, jd)
        cos_t = np.clip(np.sum(g * geom.rings.s[rings], axis=-1), -1.0, 1.0)
        f = np.sin(geom.alpha_rad - np.arccos(cos_t)) - x_star
        change = np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) <= 0)
        if change.size:
            k = int(change[np.argmin(np.abs(f[change]) + np.abs(f[change + 1]))])
            w = f[k] / (f[k] - f[k + 1]) if f[k] != f[k + 1] else 0.0
            t = float(jd[k] + w * (jd[k + 1] - jd[k]))
        else:
            t = float(jd[int(np.argmin(np.abs(f)))])
        ring = int(geom.rings.index[ring_at(geom, t)])
        first, last = int(geom.rings.index[ids[0]]), int(geom.rings.index[ids[-1]])
        out.append(
            PredictedTransit(detector, planet, number, t, ring, first, last, bool(change.size))
        )
    return out
