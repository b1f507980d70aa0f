"""beaminfer's own simulations in the generic exchange format.

From the simulator's geometry (each sample's ring: spin axis s and basis e1, e2; its
spin phase; alpha), the telescope frame (x_T, y_T, z_T) of every sample becomes a
detector-to-ecliptic quaternion, the beam centre (x*, y*) the file's ``beam_centre_*``;
the ring and its spin axis go along, so that the import computes the simulator's own
pointing Jacobians. Times are TDB seconds since the mission start.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.config.scenario import Scenario
from beaminfer.geometry.frames import telescope_frame
from beaminfer.ingest import quaternions as quat
from beaminfer.ingest.generic import write_generic
from beaminfer.simulate.mission import MissionGeometry, build_geometry


def simulation_to_generic(ds, sc: Scenario, geom: MissionGeometry | None = None):
    """The generic-format variables and attributes of a simulated transit TOD.

    Parameters
    ----------
    ds : xarray.Dataset
        A TOD written by ``beaminfer simulate`` (or :func:`beaminfer.simulate_scenario`).
    sc : Scenario
        Its scenario.
    geom : MissionGeometry, optional
        The scenario's geometry (built when not given).

    Returns
    -------
    data, attrs : dict, dict
        For :func:`beaminfer.ingest.generic.write_generic`.
    """
    geom = geom if geom is not None else build_geometry(sc, [str(ds.attrs["planet"])])
    ring = np.asarray(ds["ring"].values, dtype=np.int64)
    s, e1, e2 = geom.rings.s[ring], geom.rings.e1[ring], geom.rings.e2[ring]
    phi = np.asarray(ds["spin_phase_rad"].values, dtype=float)
    x_t, y_t, z_t = telescope_frame(s, e1, e2, geom.alpha_rad, phi)
    data = {
        "time": np.asarray(ds["time_s"].values, dtype=float),
        "quaternion": quat.from_axes(x_t, y_t, z_t),
        "signal": np.asarray(ds["total_mk"].values, dtype=float),
        "flags": np.asarray(ds["flags"].values, dtype=np.uint8),
        "ring": ring,
        "spin_axis": s,
    }
    attrs = {
        "title": f"beaminfer simulation {ds.attrs.get('scenario_name', '')}: "
        f"{ds.attrs.get('event', '')}",
        "detector": str(ds.attrs.get("scenario_name", "beaminfer")),
        "time_scale": "TDB",
        "time_epoch": str(sc.mission.start),
        "pointing_frame": "ecliptic",
        "signal_unit": "mK_RJ",
        "noise_sigma": float(ds.attrs["noise_sigma_mk"]),
        "beam_centre_x": float(ds.attrs["x_star_nominal"]),
        "beam_centre_y": float(ds.attrs["y_star_nominal"]),
        "planet_light_time": bool(sc.mission.light_time),
        "planet_aberration": bool(sc.mission.aberration),
        "sample_rate_hz": float(ds.attrs.get("sample_rate_hz", 0.0)),
    }
    return data, attrs


def export_simulation(ds, sc: Scenario, path, *, geom=None, force: bool = False) -> Path:
    """Write a simulated transit TOD in the generic exchange format.

    Parameters
    ----------
    ds : xarray.Dataset
        The simulated TOD.
    sc : Scenario
        Its scenario.
    path : path-like
        The netCDF file.
    geom : MissionGeometry, optional
        The scenario's geometry.
    force : bool
        Overwrite an existing file.
    """
    data, attrs = simulation_to_generic(ds, sc, geom)
    return write_generic(path, data, attrs, force=force)
