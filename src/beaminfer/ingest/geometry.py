"""The planet in the detector frame: apparent direction from the spacecraft, x_T, y_T.

The planet's direction is :func:`beaminfer.geometry.ephemeris.apparent_direction`, as the
simulator computes it (light time; aberration from the spacecraft's velocity), seen from
the file's spacecraft positions or from beaminfer's L2 model
(:class:`beaminfer.geometry.ephemeris.Orbit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.constants import PLANETS, SECONDS_PER_DAY
from beaminfer.errors import BeamInferError
from beaminfer.geometry.ephemeris import (
    L2_ORIGIN_BODY,
    Orbit,
    apparent_direction,
    tabulate_body,
)
from beaminfer.ingest import quaternions as quat
from beaminfer.ingest.external import ExternalTOD


@dataclass(frozen=True)
class SampledOrbit:
    """Spacecraft positions given per sample, linearly interpolated in time.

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


def spacecraft(ext: ExternalTOD, ephemeris: str = "builtin"):
    """The spacecraft's orbit: the file's positions, else beaminfer's L2 model.

    The L2 model's Sun and Earth-Moon barycentre tables start at the file's epoch, as
    the simulator's start at the mission start (the same spline knots).
    """
    if ext.sc_pos_km is not None:
        return SampledOrbit(ext.jd_tdb, ext.sc_pos_km)
    jd0, jd1 = ext.jd_epoch_tdb, float(ext.jd_tdb[-1])
    sun = tabulate_body("sun", jd0, jd1, ephemeris)
    emb = tabulate_body(L2_ORIGIN_BODY, jd0, jd1, ephemeris)
    return Orbit(sun, emb, jd_ref=jd0)


def planet_in_frame(ext: ExternalTOD, planet: str, ephemeris: str = "builtin"):
    """The planet's direction, distance and direction cosines in the detector frame.

    Parameters
    ----------
    ext : ExternalTOD
        The input.
    planet : str
        A planet of :data:`beaminfer.constants.PLANETS`.
    ephemeris : str
        "builtin" or a JPL kernel path, as ``mission.ephemeris``.

    Returns
    -------
    g : numpy.ndarray, shape (n, 3)
        Unit apparent directions (ecliptic).
    distance_km : numpy.ndarray, shape (n,)
        Light-time-corrected distances.
    xyz : numpy.ndarray, shape (3, n)
        g.x_T, g.y_T, g.z_T.
    """
    if planet not in PLANETS:
        raise BeamInferError(f"--planet: unknown planet {planet!r} (one of {', '.join(PLANETS)})")
    body = tabulate_body(planet, ext.jd_epoch_tdb, float(ext.jd_tdb[-1]), ephemeris)
    orbit = spacecraft(ext, ephemeris)
    g, dist = apparent_direction(
        body, orbit, ext.jd_tdb, light_time=ext.light_time, aberration=ext.aberration
    )
    ax, ay, az = quat.axes(ext.quat)
    xyz = np.stack([np.einsum("ij,ij->i", g, a) for a in (ax, ay, az)])
    return g, dist, xyz
