"""The true beam of a scenario with ``[beam] kind = "grid"``: a tabulated `GridBeam`.

``beam.grid_file`` names either a GRASP grid file (``.grd``, read by
`GridBeam.from_grasp`) or a physical-optics TOML file (``.toml``, computed by
`physical_optics_beam`). A relative path is resolved against the folder of the
scenario file: reading the file makes it absolute in the scenario's text
(:func:`beaminfer.config.paths.anchor_paths`), so copies of that text resolve it alike;
only text never read from a file (``loads(text, "<...>")``) resolves against the
working directory. The scenario's ``beam.x_star``, ``beam.y_star`` are the beam centre:
the grid's offsets (u, v) are taken from that point, whatever centre the file names.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from pathlib import Path

from beaminfer.constants import ARCMIN_PER_RAD
from beaminfer.errors import BeamInferError, ScenarioError
from beaminfer.formats.files import sha256_file
from beaminfer.instrument.grid_beam import GridBeam, gaussian_fit
from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam

__all__ = ["resolve_grid_file", "load_grid_beam", "grid_beam_attrs"]

GRASP_SUFFIXES = (".grd",)
PO_SUFFIXES = (".toml",)


def resolve_grid_file(sc) -> Path:
    """Absolute path of ``beam.grid_file`` (relative paths: against the scenario's folder)."""
    name = sc.beam.grid_file
    if not name:
        raise ScenarioError("beam.grid_file is required for kind = 'grid'")
    p = Path(name).expanduser()
    if not p.is_absolute():
        base = Path(sc.path).parent if sc.path and not sc.path.startswith("<") else Path.cwd()
        p = base / p
    p = p.resolve()
    if not p.is_file():
        raise ScenarioError(f"beam.grid_file: file not found: {p}")
    suffix = p.suffix.lower()
    if suffix not in GRASP_SUFFIXES + PO_SUFFIXES:
        raise ScenarioError(
            f"beam.grid_file: {p.name} is neither a GRASP grid (.grd) nor a physical-optics "
            "beam file (.toml)"
        )
    return p


@lru_cache(maxsize=8)
def _load(path: str, mtime_ns: int, x_star: float, y_star: float) -> GridBeam:
    p = Path(path)
    try:
        if p.suffix.lower() in GRASP_SUFFIXES:
            beam = GridBeam.from_grasp(p, x_star=x_star, y_star=y_star)
        else:
            po = load_physical_optics(p)
            po = dataclasses.replace(po, x_star=x_star, y_star=y_star)
            beam = physical_optics_beam(po)
    except ScenarioError as exc:
        raise ScenarioError(f"beam.grid_file: {exc}") from None
    except BeamInferError as exc:
        raise ScenarioError(f"beam.grid_file = {p}: {exc}") from None
    beam.meta["source"] = str(p)
    return beam


def load_grid_beam(sc) -> GridBeam:
    """The `GridBeam` of a scenario with ``beam.kind = "grid"``, centred on its (x*, y*).

    Loaded once per file, modification time and centre (cached).

    Raises
    ------
    ScenarioError
        The file is missing, of an unknown type, or not a valid beam file.
    """
    p = resolve_grid_file(sc)
    return _load(str(p), p.stat().st_mtime_ns, float(sc.beam.x_star), float(sc.beam.y_star))


def grid_beam_attrs(beam: GridBeam, level_db: float = -20.0) -> dict:
    """TOD attributes describing a grid beam: source, solid angle, main-lobe fit."""
    src = str(beam.meta.get("source", ""))
    shape = gaussian_fit(beam, level_db)
    eps_deg = math.degrees(shape.angle_rad)
    u0, v0 = beam.peak_offset()
    return {
        "grid_source": src,
        "grid_sha256": sha256_file(src) if src and Path(src).is_file() else "",
        "grid_model": str(beam.meta.get("model", "grasp")),
        "grid_shape": f"{beam.u_rad.size}x{beam.v_rad.size}",
        "grid_step_arcmin": beam.du_rad * ARCMIN_PER_RAD,
        "grid_omega_main_sr": beam.omega_main_sr,
        "grid_main_beam_fraction": beam.main_beam_fraction(level_db=level_db),
        "grid_main_lobe_level_db": level_db,
        "grid_fit_level_db": level_db,
        "grid_fit_fwhm_arcmin": shape.fwhm_rad * ARCMIN_PER_RAD,
        "grid_fit_sigma_arcmin": shape.sigma_rad * ARCMIN_PER_RAD,
        "grid_fit_r": shape.ellipticity,
        "grid_fit_eps_deg": eps_deg,
        "grid_fit_x_star": beam.x_star + shape.u0_rad,
        "grid_fit_y_star": beam.y_star + shape.v0_rad,
        "grid_peak_x": beam.x_star + u0,
        "grid_peak_y": beam.y_star + v0,
    }
