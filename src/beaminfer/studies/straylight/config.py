"""The ``[straylight]`` table of a scenario TOML file, validated.

Every key is optional; the tables are built with the one schema
(:mod:`beaminfer.config.schema`), so an unknown key or a value of the wrong type is a
:class:`~beaminfer.errors.ScenarioError` naming the file and the key. The scan keys are
the fields of :class:`~beaminfer.studies.straylight.scan_simple.SimpleScan`, at the top
of the table. See docs/straylight.md for the table with defaults and units.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

from beaminfer.config.scenario import read_extension_table
from beaminfer.config.schema import build, coerce, reject_unknown, require
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR
from beaminfer.errors import ScenarioError
from beaminfer.studies.straylight.bodies import BODY_RADII_KM, BODY_TEMPERATURES_K, Body
from beaminfer.studies.straylight.grasp_cut import CutPattern
from beaminfer.studies.straylight.pattern import ParametricPattern, SpilloverLobe
from beaminfer.studies.straylight.scan_simple import SimpleScan

DEFAULT_BEAM_CENTER = (DESIGN_X_STAR, DESIGN_Y_STAR)
DEFAULT_PRECESSION_DEG = 10.0
_SCAN_KEYS = frozenset(f.name for f in dataclasses.fields(SimpleScan) if f.init)
_PATTERN_KINDS = ("parametric", "grasp")
_PARAMETRIC_KEYS = frozenset(
    f.name for f in dataclasses.fields(ParametricPattern) if f.name != "lobes"
)
#: Pattern terms that ``false`` drops (the pattern takes None for them).
_OPTIONAL_LEVELS = ("near_level_db", "antispill_level_db")
_LOBE_KEYS = tuple(f.name for f in dataclasses.fields(SpilloverLobe))


@dataclass(frozen=True)
class StraylightTable:
    """The keys of ``[straylight]`` besides the scan's (the fields of ``SimpleScan``)."""

    precession: bool = False
    beam_center: tuple = DEFAULT_BEAM_CENTER
    bodies: tuple = tuple(BODY_RADII_KM)
    nside: int = 128
    n_workers: int = 2
    block_rings: int = 24
    temperatures_k: dict = field(default_factory=dict)
    pattern: dict = field(default_factory=dict)


#: ``[straylight.temperatures_k]``: one key per body, the paper's temperatures by default.
Temperatures = dataclasses.make_dataclass(
    "Temperatures",
    [(name, float, field(default=t)) for name, t in BODY_TEMPERATURES_K.items()],
    frozen=True,
)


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


def _lobes(value, where: str) -> tuple[SpilloverLobe, ...]:
    section = "straylight.pattern.lobes"
    out = []
    for i, lobe in enumerate(coerce(section, (), value)):
        name = f"{section}[{i}]"
        lobe = coerce(name, {}, lobe)
        reject_unknown(lobe, _LOBE_KEYS, where or "<table>", name)
        missing = [k for k in sorted(_LOBE_KEYS) if k not in lobe]
        require(not missing, f"{name} lacks {', '.join(missing)}")
        out.append(SpilloverLobe(**{k: coerce(f"{name}.{k}", 0.0, v) for k, v in lobe.items()}))
    return tuple(out)


def _pattern(table: dict, base: Path, where: str):
    section = "straylight.pattern"
    table = coerce(section, {}, table)
    reject_unknown(table, {"kind", "file", "lobes"} | _PARAMETRIC_KEYS, where or "<table>", section)
    kind = coerce(f"{section}.kind", "", table.get("kind", "parametric"))
    if kind == "grasp":
        extra = sorted(set(table) - {"kind", "file"})
        if extra:
            raise ScenarioError(
                f"{section}.{extra[0]} is a parametric key; a 'grasp' pattern takes only 'file'"
            )
        require("file" in table, f"{section}.kind = 'grasp' needs {section}.file")
        path = Path(coerce(f"{section}.file", "", table["file"]))
        if not path.is_absolute():
            path = base / path
        return CutPattern.from_file(path), {"kind": "grasp", "file": str(path)}
    require(kind in _PATTERN_KINDS, f"{section}.kind = {kind!r}: choose 'parametric' or 'grasp'")
    require("file" not in table, f"{section}.file needs kind = 'grasp'")
    dropped = {k: None for k in _OPTIONAL_LEVELS if table.get(k) is False}
    levels = {k: v for k, v in table.items() if k in _PARAMETRIC_KEYS and k not in dropped}
    pattern = build(ParametricPattern, levels, section, where)
    if "lobes" in table:
        dropped["lobes"] = _lobes(table["lobes"], where)
    if dropped:
        pattern = dataclasses.replace(pattern, **dropped)
    desc = dataclasses.asdict(pattern)
    desc["kind"] = "parametric"
    return pattern, desc


def _bodies(top: StraylightTable, where: str) -> tuple[Body, ...]:
    temps = build(Temperatures, top.temperatures_k, "straylight.temperatures_k", where)
    require(bool(top.bodies), "straylight.bodies is empty")
    bodies = []
    for name in top.bodies:
        key = str(name).lower()
        require(
            key in BODY_RADII_KM,
            f"straylight.bodies: unknown body {name!r}; choose sun, earth, moon",
        )
        bodies.append(Body(key, BODY_RADII_KM[key], getattr(temps, key)))
    require(
        len({b.name for b in bodies}) == len(bodies),
        f"straylight.bodies lists a body twice: {list(top.bodies)}",
    )
    return tuple(bodies)


def parse_straylight(
    table: dict, base: str | os.PathLike = ".", where: str = "", **overrides
) -> StraylightConfig:
    """Validate a ``[straylight]`` table.

    Parameters
    ----------
    table : dict
        The raw table ({} gives every default).
    base : str or os.PathLike
        Folder that a relative GRASP ``file`` is resolved against.
    where : str
        The file, for messages.
    **overrides
        ``nside`` and ``precession``: when not None, they win over the table.

    Returns
    -------
    StraylightConfig
    """
    reject_unknown(
        table,
        _SCAN_KEYS | {f.name for f in dataclasses.fields(StraylightTable)},
        where or "<table>",
        "straylight",
    )
    top = build(
        StraylightTable,
        {k: v for k, v in table.items() if k not in _SCAN_KEYS},
        "straylight",
        where,
    )
    scan_kw = {k: v for k, v in table.items() if k in _SCAN_KEYS}
    precession = overrides.get("precession")
    if precession is None:
        precession = top.precession
    if precession:
        scan_kw.setdefault("precession_deg", DEFAULT_PRECESSION_DEG)
    else:
        scan_kw["precession_deg"] = 0.0
    scan = build(SimpleScan, scan_kw, "straylight", where)
    bodies = _bodies(top, where)

    center = top.beam_center
    require(len(center) == 2, f"straylight.beam_center = {list(center)!r} must be [x*_T, y*_T]")
    x_star, y_star = (coerce("straylight.beam_center", 0.0, v) for v in center)
    pattern, desc = _pattern(top.pattern, Path(base), where)
    nside = overrides.get("nside") or top.nside
    require(nside >= 1 and not nside & (nside - 1), f"nside = {nside} must be a power of 2")
    require(
        top.n_workers >= 1 and top.block_rings >= 1,
        "straylight.n_workers and straylight.block_rings must be >= 1",
    )
    return StraylightConfig(
        scan, pattern, bodies, nside, x_star, y_star, top.n_workers, top.block_rings, desc
    )


def load_straylight(path: str | os.PathLike, **overrides) -> tuple[StraylightConfig, str]:
    """Read a scenario file's ``[straylight]`` table (absent: all defaults) and its text.

    Parameters
    ----------
    path : str or os.PathLike
        The scenario TOML.
    **overrides
        As :func:`parse_straylight`.

    Returns
    -------
    tuple of (StraylightConfig, str)
    """
    path = Path(path)
    table, text = read_extension_table(path, "straylight")
    return parse_straylight(table, base=path.parent, where=str(path), **overrides), text
