"""``beaminfer ephemeris``: a scenario's planet track and predicted transits, as CSV files.

Two files, written together (all or nothing, :func:`beaminfer.formats.files.atomic_group`):

- ``FILE.csv``: per planet and time of the grid, the planet's apparent direction from the
  scenario's spacecraft (ICRS RA/Dec, ecliptic longitude/latitude), its distance, its angle
  from the spin axis and the ring (:func:`beaminfer.simulate.predict.planet_track`);
- ``FILE_transits.csv``: per detector (the scenario's beam, or every detector of a
  focal-plane file) and planet, the predicted transit times
  (:func:`beaminfer.simulate.predict.predict_transits`).

Both start with ``#`` lines recording the beaminfer version, the scenario (file and
SHA-256 of its text), where the spacecraft and the planets come from and the grid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_group, refuse_existing
from beaminfer.formats.provenance import sha256_text, version_record

__all__ = ["transits_path", "write_ephemeris"]

TRACK_COLUMNS = (
    "planet",
    "jd_tdb",
    "time_utc",
    "ra_deg",
    "dec_deg",
    "ecl_lon_deg",
    "ecl_lat_deg",
    "distance_km",
    "spin_axis_angle_deg",
    "ring",
)
TRANSIT_COLUMNS = (
    "detector",
    "planet",
    "transit",
    "jd_tdb",
    "time_utc",
    "ring",
    "first_ring",
    "last_ring",
    "crosses",
)


def transits_path(out) -> Path:
    """The transit table written beside ``out``: ``<stem>_transits.csv``."""
    out = Path(out)
    return out.with_name(f"{out.stem}_transits.csv")


def _utc(jd_tdb) -> list[str]:
    from astropy.time import Time

    jd = np.atleast_1d(np.asarray(jd_tdb, dtype=float))
    if jd.size == 0:
        return []
    return list(Time(jd, format="jd", scale="tdb").utc.isot)


def _header(sc, geom, step_h: float, detectors) -> list[str]:
    lines = [f"# {k}: {v}" for k, v in version_record().items()]
    lines += [
        f"# scenario: {sc.path}",
        f"# scenario_sha256: {sha256_text(sc.text)}",
        f"# mission_start_tdb: {sc.mission.start}",
        f"# duration_days: {sc.mission.duration_days:g}",
        f"# ephemeris: {sc.mission.ephemeris}",
        *(f"# {k}: {v}" for k, v in geom.ephemeris_attrs().items()),
        f"# light_time: {sc.mission.light_time}",
        f"# aberration: {sc.mission.aberration}",
        f"# step_h: {step_h:g}",
        f"# detectors: {', '.join(name for name, _ in detectors)}",
    ]
    return lines


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v)).lower()
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.12g}"
    return str(v)


def _table(header, columns, rows) -> str:
    lines = [*header, ",".join(columns)]
    lines += [",".join(_fmt(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_ephemeris(
    sc,
    out,
    *,
    step_h: float = 1.0,
    planets=None,
    focalplane=None,
    force: bool = False,
) -> list[Path]:
    """Write a scenario's planet track and predicted transits (module docstring).

    Parameters
    ----------
    sc : beaminfer.config.scenario.Scenario
        The scenario (its mission, scanning, beam and targets).
    out : path-like
        The track's CSV file; the transits go to :func:`transits_path` of it.
    step_h : float
        The track's time step (hours), from the mission start to its end.
    planets : iterable of str, optional
        The planets (default ``targets.planets``).
    focalplane : FocalPlane, optional
        Detectors whose transits are predicted (default: the scenario's beam, named
        "beam").
    force : bool
        Overwrite existing files.

    Returns
    -------
    list of Path
        The track and the transit table.

    Raises
    ------
    BeamInferError
        A step that is not positive, or more than 10 million rows; an ephemeris file that
        does not cover the mission; existing outputs without ``force``.
    """
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.predict import planet_track, predict_transits

    if not step_h > 0:
        raise BeamInferError("--step-h must be > 0")
    n = int(np.floor(sc.mission.duration_days * 24.0 / step_h + 1e-9)) + 1
    names = tuple(planets) if planets else sc.targets.planets
    if n * len(names) > 10_000_000:
        raise BeamInferError(f"--step-h {step_h:g}: {n * len(names)} rows, more than 1e7")
    paths = [Path(out), transits_path(out)]
    refuse_existing(paths, force)
    if focalplane is None:
        detectors = [("beam", sc.beam.x_star)]
    else:
        detectors = [(d.name, d.centre[0]) for d in focalplane.detectors]
    geom = build_geometry(sc, planets=names)
    jd = geom.jd_start + np.arange(n) * step_h / 24.0
    utc = _utc(jd)
    track_rows = []
    for p in names:
        tr = planet_track(geom, p, jd)
        cols = [tr[c] for c in TRACK_COLUMNS[3:]]
        track_rows += [(p, f"{jd[i]:.9f}", utc[i], *(c[i] for c in cols)) for i in range(n)]
    events = [
        ev
        for name, x_star in detectors
        for p in names
        for ev in predict_transits(geom, p, name, x_star, sc.scanning.patch_half_width_deg)
    ]
    ev_utc = _utc([ev.jd_tdb for ev in events])
    transit_rows = [
        (
            ev.detector,
            ev.planet,
            ev.number,
            f"{ev.jd_tdb:.9f}",
            ev_utc[i],
            ev.ring,
            ev.first_ring,
            ev.last_ring,
            ev.crosses,
        )
        for i, ev in enumerate(events)
    ]
    header = _header(sc, geom, step_h, detectors)
    texts = [
        _table(header, TRACK_COLUMNS, track_rows),
        _table(header, TRANSIT_COLUMNS, transit_rows),
    ]
    with atomic_group(paths, force=force) as tmps:
        for text, tmp in zip(texts, tmps, strict=True):
            Path(tmp).write_text(text)
    return paths
