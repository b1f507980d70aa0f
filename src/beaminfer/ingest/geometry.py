"""The planet in the detector frame: apparent direction from the spacecraft, x_T, y_T.

The planet's direction is :func:`beaminfer.geometry.spacecraft.planet_seen`, as the
simulator computes it (light time; aberration from the spacecraft's velocity), seen from
the file's spacecraft positions, a spacecraft state table, or beaminfer's L2 model
(:func:`beaminfer.geometry.spacecraft.make_orbit`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.constants import PLANETS
from beaminfer.errors import BeamInferError
from beaminfer.geometry.ephemeris import tabulate_body
from beaminfer.geometry.spacecraft import OrbitChoice, make_orbit, planet_seen
from beaminfer.ingest import quaternions as quat
from beaminfer.ingest.external import ExternalTOD


def spacecraft(ext: ExternalTOD, ephemeris: str = "builtin", table=None, *, span=None):
    """The spacecraft's orbit: the file's positions, else a state table, else the L2 model.

    Parameters
    ----------
    ext : ExternalTOD
        The input; its own spacecraft positions, when it has them, are used.
    ephemeris : str
        The planetary ephemeris ("builtin", a DE name, a kernel path).
    table : StateTable, optional
        A spacecraft state table (``beaminfer import --spacecraft-ephemeris``,
        :func:`beaminfer.formats.ephemeris_tables.read_state_table`), used where the file
        carries no positions.
    span : tuple of float, optional
        (first, last) TDB Julian date the orbit must serve (default: the file's epoch and
        last sample). The L2 model's Sun and Earth-Moon barycentre tables start at the
        first, as the simulator's start at the mission start (the same spline knots).

    Returns
    -------
    SampledOrbit, TabulatedOrbit or Orbit
    """
    jd0, jd1 = span if span is not None else (ext.jd_epoch_tdb, float(ext.jd_tdb[-1]))
    if ext.sc_pos_km is not None:
        jd = ext.sc_jd_tdb if ext.sc_jd_tdb is not None else ext.jd_tdb
        if jd.size != ext.sc_pos_km.shape[0]:
            raise BeamInferError(
                f"{ext.source}: spacecraft_position_km must have one row per position time"
            )
        if ext.jd_tdb[0] < jd[0] - 1e-9 or ext.jd_tdb[-1] > jd[-1] + 1e-9:
            raise BeamInferError(f"{ext.source}: the spacecraft positions do not cover the TOD")
        return make_orbit(OrbitChoice(positions=(jd, ext.sc_pos_km)), jd0, jd1, ephemeris)
    orbit = make_orbit(OrbitChoice(table=table), jd0, jd1, ephemeris)
    if table is not None:
        orbit.require_span(float(ext.jd_tdb[0]), float(ext.jd_tdb[-1]), "the TOD")
    return orbit


def spacecraft_source(ext: ExternalTOD, table=None) -> dict:
    """Where the spacecraft's positions come from, as ``import_spacecraft*`` attributes."""
    if ext.sc_pos_km is not None:
        return {"import_spacecraft": "file"}
    if table is not None:
        return {
            "import_spacecraft": "spacecraft ephemeris",
            "import_spacecraft_ephemeris": Path(table.source).name,
            "import_spacecraft_ephemeris_sha256": table.sha256,
        }
    return {"import_spacecraft": "beaminfer L2 model"}


#: The planet's direction is computed exactly at the first and last sample of every bin of
#: this many seconds and interpolated linearly in between to find the candidate samples
#: (error ~1e-11 rad from L2); the candidates' directions are then computed exactly.
COARSE_STEP_S = 60.0
#: Margin (rad) of the candidates around the patch, far above the interpolation error.
COARSE_MARGIN = 1e-4


def _coarse_knots(time_s: np.ndarray) -> np.ndarray:
    """Indices of the first and last sample of every ``COARSE_STEP_S`` bin."""
    b = np.floor(time_s / COARSE_STEP_S)
    first = np.flatnonzero(np.diff(b)) + 1
    return np.unique(np.concatenate([[0], first, first - 1, [time_s.size - 1]]))


def planet_in_frame(
    ext: ExternalTOD,
    planet: str,
    patch: tuple[float, float, float],
    ephemeris: str = "builtin",
    *,
    body=None,
    orbit=None,
):
    """The samples that see the planet in the patch, with its direction and cosines there.

    The planet's apparent direction is found for every sample by a coarse pass
    (:data:`COARSE_STEP_S`), then computed exactly for the samples within
    :data:`COARSE_MARGIN` of the patch.

    Parameters
    ----------
    ext : ExternalTOD
        The input.
    planet : str
        A planet of :data:`beaminfer.constants.PLANETS`.
    patch : tuple of float
        (x*, y*, h): the patch |x - x*| <= h, |y - y*| <= h (and z > 0).
    ephemeris : str
        "builtin" or a JPL kernel path, as ``mission.ephemeris``.
    body : BodyTable, optional
        The planet's table (default: tabulated over the file's span).
    orbit : optional
        The spacecraft's orbit (default: :func:`spacecraft`).

    Returns
    -------
    idx : numpy.ndarray of int
        The samples in the patch.
    g : numpy.ndarray, shape (k, 3)
        Unit apparent directions there (ecliptic).
    distance_km : numpy.ndarray, shape (k,)
        Light-time-corrected distances.
    xyz : numpy.ndarray, shape (3, k)
        g.x_T, g.y_T, g.z_T.
    """
    if planet not in PLANETS:
        raise BeamInferError(f"--planet: unknown planet {planet!r} (one of {', '.join(PLANETS)})")
    x_star, y_star, h = patch
    if body is None:
        body = tabulate_body(planet, ext.jd_epoch_tdb, float(ext.jd_tdb[-1]), ephemeris)
    if orbit is None:
        orbit = spacecraft(ext, ephemeris)

    def direction(jd):
        return planet_seen(body, orbit, jd, light_time=ext.light_time, aberration=ext.aberration)

    knots = _coarse_knots(ext.time_s)
    g_k, _ = direction(ext.jd_tdb[knots])
    g = np.stack([np.interp(ext.time_s, ext.time_s[knots], g_k[:, c]) for c in range(3)], -1)
    ax, ay, az = quat.axes(ext.quat)
    x, y, z = (np.einsum("ij,ij->i", g, a) for a in (ax, ay, az))
    m = h + COARSE_MARGIN
    cand = np.flatnonzero((np.abs(x - x_star) <= m) & (np.abs(y - y_star) <= m) & (z > 0))
    g, dist = direction(ext.jd_tdb[cand])
    xyz = np.stack([np.einsum("ij,ij->i", g, a[cand]) for a in (ax, ay, az)])
    keep = (np.abs(xyz[0] - x_star) <= h) & (np.abs(xyz[1] - y_star) <= h) & (xyz[2] > 0)
    return cand[keep], g[keep], dist[keep], xyz[:, keep]
