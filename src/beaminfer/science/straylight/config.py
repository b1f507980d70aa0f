"""The ``[straylight]`` table of a scenario TOML file, validated.

Every key is optional; unknown keys are an error naming the key. See
docs/straylight.md for the table with defaults and units.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

from beaminfer.errors import ScenarioError
from beaminfer.science.straylight.bodies import BODY_RADII_KM, BODY_TEMPERATURES_K, Body
from beaminfer.science.straylight.grasp_cut import CutPattern
from beaminfer.science.straylight.pattern import ParametricPattern, SpilloverLobe
from beaminfer.science.straylight.scan_simple import SimpleScan

_SCAN_KEYS = {
    "start": str,
    "duration_days": float,
    "ring_hours": float,
    "alpha_deg": float,
    "sample_arcmin": float,
    "precession_deg": float,
    "precession_period_days": float,
    "precession_phase_deg": float,
    "l2_distance_km": float,
}
_TOP_KEYS = {
    **_SCAN_KEYS,
    "precession": bool,
    "beam_center": list,
    "bodies": list,
    "nside": int,
    "n_workers": int,
    "block_rings": int,
    "temperatures_k": dict,
    "pattern": dict,
}
_PATTERN_FLOAT_KEYS = {f.name for f in dataclasses.fields(ParametricPattern) if f.name != "lobes"}
_OPTIONAL_LEVELS = {"near_level_db", "antispill_level_db"}
_LOBE_KEYS = {f.name for f in dataclasses.fields(SpilloverLobe)}
DEFAULT_BEAM_CENTER = (-5.76035e-2, 7.91971e-2)
DEFAULT_PRECESSION_DEG = 10.0


@dataclass(frozen=True)
class StraylightConfig:
    """Everything a straylight run needs, from the scenario's ``[straylight]`` table."""

    scan: SimpleScan
    pattern: object
    bodies: tuple[Body, ...]
    nside: int = 128
    x_star: float = DEFAULT_BEAM_CENTER[0]
    y_star: float = DEFAULT_BEAM_CENTER[1]
    n_workers: int = 2
    block_rings: int = 24
    pattern_description: dict = dataclasses.field(default_factory=dict)


def _typed(value, kind, key: str):
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"{key} = {value!r} must be a number")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{key} = {value!r} must be an integer")
        return int(value)
    if not isinstance(value, kind):
        raise ScenarioError(f"{key} = {value!r} must be a {kind.__name__}")
    return value


def _check_keys(table: dict, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ScenarioError(
                f"unknown key {where}.{key}; allowed keys: {', '.join(sorted(allowed))}"
            )


def _pattern(table: dict, base: Path):
    _check_keys(table, {"kind", "file", "lobes"} | _PATTERN_FLOAT_KEYS, "straylight.pattern")
    kind = _typed(table.get("kind", "parametric"), str, "straylight.pattern.kind")
    if kind == "grasp":
        extra = set(table) - {"kind", "file"}
        if extra:
            raise ScenarioError(
                f"straylight.pattern.{sorted(extra)[0]} is a parametric key; a 'grasp' pattern"
                " takes only 'file'"
            )
        if "file" not in table:
            raise ScenarioError("straylight.pattern.kind = 'grasp' needs straylight.pattern.file")
        path = Path(_typed(table["file"], str, "straylight.pattern.file"))
        if not path.is_absolute():
            path = base / path
        return CutPattern.from_file(path), {"kind": "grasp", "file": str(path)}
    if kind != "parametric":
        raise ScenarioError(f"straylight.pattern.kind = {kind!r}: choose 'parametric' or 'grasp'")
    if "file" in table:
        raise ScenarioError("straylight.pattern.file needs kind = 'grasp'")
    kwargs = {}
    for key in _PATTERN_FLOAT_KEYS & set(table):
        value = table[key]
        if key in _OPTIONAL_LEVELS and value is False:
            kwargs[key] = None
        else:
            kwargs[key] = _typed(value, float, f"straylight.pattern.{key}")
    if "lobes" in table:
        lobes = _typed(table["lobes"], list, "straylight.pattern.lobes")
        out = []
        for i, lobe in enumerate(lobes):
            where = f"straylight.pattern.lobes[{i}]"
            lobe = _typed(lobe, dict, where)
            _check_keys(lobe, _LOBE_KEYS, where)
            missing = _LOBE_KEYS - set(lobe)
            if missing:
                raise ScenarioError(f"{where} lacks {', '.join(sorted(missing))}")
            out.append(
                SpilloverLobe(**{k: _typed(v, float, f"{where}.{k}") for k, v in lobe.items()})
            )
        kwargs["lobes"] = tuple(out)
    pattern = ParametricPattern(**kwargs)
    desc = dataclasses.asdict(pattern)
    desc["kind"] = "parametric"
    return pattern, desc


def parse_straylight(table: dict, base: str | os.PathLike = ".", **overrides) -> StraylightConfig:
    """Validate a ``[straylight]`` table; ``overrides`` (nside, precession) win over it."""
    _check_keys(table, _TOP_KEYS, "straylight")
    for key, kind in _TOP_KEYS.items():
        if key in table:
            _typed(table[key], kind, f"straylight.{key}")
    scan_kw = {
        k: _typed(table[k], kind, f"straylight.{k}") for k, kind in _SCAN_KEYS.items() if k in table
    }
    precession = overrides.get("precession")
    if precession is None:
        precession = bool(table.get("precession", False))
    if precession:
        scan_kw.setdefault("precession_deg", DEFAULT_PRECESSION_DEG)
    else:
        scan_kw["precession_deg"] = 0.0
    scan = SimpleScan(**scan_kw)

    temps = _typed(table.get("temperatures_k", {}), dict, "straylight.temperatures_k")
    _check_keys(temps, set(BODY_RADII_KM), "straylight.temperatures_k")
    names = _typed(table.get("bodies", list(BODY_RADII_KM)), list, "straylight.bodies")
    if not names:
        raise ScenarioError("straylight.bodies is empty")
    bodies = []
    for name in names:
        key = str(name).lower()
        if key not in BODY_RADII_KM:
            raise ScenarioError(
                f"straylight.bodies: unknown body {name!r}; choose sun, earth, moon"
            )
        t = _typed(
            temps.get(key, BODY_TEMPERATURES_K[key]), float, f"straylight.temperatures_k.{key}"
        )
        bodies.append(Body(key, BODY_RADII_KM[key], t))
    if len({b.name for b in bodies}) != len(bodies):
        raise ScenarioError(f"straylight.bodies lists a body twice: {names}")

    center = table.get("beam_center", list(DEFAULT_BEAM_CENTER))
    if len(center) != 2:
        raise ScenarioError(f"straylight.beam_center = {center!r} must be [x*_T, y*_T]")
    x_star, y_star = (_typed(v, float, "straylight.beam_center") for v in center)

    pattern, desc = _pattern(
        _typed(table.get("pattern", {}), dict, "straylight.pattern"), Path(base)
    )
    nside = overrides.get("nside") or _typed(table.get("nside", 128), int, "straylight.nside")
    if nside < 1 or nside & (nside - 1):
        raise ScenarioError(f"nside = {nside} must be a power of 2")
    n_workers = _typed(table.get("n_workers", 2), int, "straylight.n_workers")
    block_rings = _typed(table.get("block_rings", 24), int, "straylight.block_rings")
    if n_workers < 1 or block_rings < 1:
        raise ScenarioError("straylight.n_workers and straylight.block_rings must be >= 1")
    return StraylightConfig(
        scan, pattern, tuple(bodies), nside, x_star, y_star, n_workers, block_rings, desc
    )


def load_straylight(path: str | os.PathLike, **overrides) -> tuple[StraylightConfig, str]:
    """Read a scenario file's ``[straylight]`` table (absent: all defaults) and its text."""
    from beaminfer.config.scenario import read_extension_table

    path = Path(path)
    table, text = read_extension_table(path, "straylight")
    return parse_straylight(table, base=path.parent, **overrides), text
