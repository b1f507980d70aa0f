"""The ``[cmb]`` table of a scenario TOML and the fitted-Gaussian JSON file, validated.

Every key is optional (docs/cmb_convolution.md lists them). The tables are built with
the one schema (:mod:`beaminfer.config.schema`): an unknown key or a value of the wrong
type is a :class:`~beaminfer.errors.ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from beaminfer.config.scenario import read_extension_table
from beaminfer.config.schema import build, require
from beaminfer.errors import ScenarioError
from beaminfer.studies.cmb.study import STANDIN_LOBE, TABLE2_CIRCULAR, TABLE2_ELLIPTICAL

#: The beams the study knows, in the default order of ``beaminfer cmb-tod``.
BEAM_NAMES = ("realistic", "elliptical", "circular")
#: The kinds of the realistic beam: the physical-optics grid beam, or the stand-in.
REALISTIC_KINDS = ("standin", "physical_optics")


@dataclass(frozen=True)
class CmbScan:
    """``[cmb.scan]``: the scan circles (the arguments of ``scan_circles``)."""

    alpha_deg: float = 80.0
    n_circles: int = 3
    spin_step_arcmin: float = 2.5
    sample_step_arcmin: float = 5.0
    lon0_deg: float = 0.0


@dataclass(frozen=True)
class GaussianFit:
    """A Gaussian beam of the study: paper Eq. 1 (sigma, r, eps) at its centre (x0, y0).

    The defaults are the paper's Table 2 elliptical fit; :data:`CIRCULAR_FIT` is its
    circular fit.
    """

    sigma_arcmin: float = TABLE2_ELLIPTICAL["sigma_arcmin"]
    r: float = TABLE2_ELLIPTICAL["r"]
    eps_deg: float = TABLE2_ELLIPTICAL["eps_deg"]
    x0: float = TABLE2_ELLIPTICAL["x0"]
    y0: float = TABLE2_ELLIPTICAL["y0"]


#: The paper's Table 2 circular fit (r = 1, eps = 0).
CIRCULAR_FIT = GaussianFit(r=1.0, eps_deg=0.0, **TABLE2_CIRCULAR)


@dataclass(frozen=True)
class RealisticBeam:
    """``[cmb.realistic]``: the stand-in beam's parameters, or a physical-optics file.

    ``kind = "standin"`` uses the Eq. 1 core (defaults: Table 2 elliptical) and the
    coma-like lobe; ``kind = "physical_optics"`` reads ``grid_file`` (a physical-optics
    TOML, resolved against the scenario's folder) and centres it on (x0, y0).
    """

    kind: str = "standin"
    sigma_arcmin: float = TABLE2_ELLIPTICAL["sigma_arcmin"]
    r: float = TABLE2_ELLIPTICAL["r"]
    eps_deg: float = TABLE2_ELLIPTICAL["eps_deg"]
    x0: float = TABLE2_ELLIPTICAL["x0"]
    y0: float = TABLE2_ELLIPTICAL["y0"]
    lobe_amplitude: float = STANDIN_LOBE["amplitude"]
    lobe_offset_sigma: float = STANDIN_LOBE["offset_sigma"]
    lobe_width_sigma: float = STANDIN_LOBE["width_sigma"]
    grid_file: str = ""


@dataclass(frozen=True)
class CmbConfig:
    """The ``[cmb]`` table: sky, band limits, scan and beams.

    ``cl_file`` empty means the packaged spectrum; a relative path is resolved against the
    scenario's folder.
    """

    seed: int = 1234
    cl_file: str = ""
    cl_kind: str = "cl"
    cl_unit: str = "uK"
    cl_column: int = 1
    lmax: int = 1200
    mmax: int = 8
    nthreads: int = 2
    epsilon: float = 1e-7
    scan: CmbScan = field(default_factory=CmbScan)
    circular: GaussianFit = CIRCULAR_FIT
    elliptical: GaussianFit = field(default_factory=GaussianFit)
    realistic: RealisticBeam = field(default_factory=RealisticBeam)

    @property
    def realistic_is_standin(self) -> bool:
        """Whether the realistic beam is the stand-in (not a physical-optics beam)."""
        return self.realistic.kind == "standin"


_SUBTABLES = ("scan", "circular", "elliptical", "realistic")


def given(cls: type, table: dict, section: str, where: str = "") -> dict:
    """The keys of ``table``, checked by the schema of ``cls``, to merge onto a default.

    Parameters
    ----------
    cls : type
        The schema dataclass of the table.
    table : dict
        The raw table.
    section, where : str
        Its dotted name and the file, for messages.

    Returns
    -------
    dict
        Key -> typed value, for the keys present in ``table`` only.
    """
    built = build(cls, table, section, where)
    return {key: getattr(built, key) for key in table}


def _resolve(path: str, base: Path) -> str:
    return path if Path(path).is_absolute() else str((base / path).resolve())


def parse_cmb(table: dict, base: str | Path = ".", where: str = "") -> CmbConfig:
    """Validate a raw ``[cmb]`` table.

    Parameters
    ----------
    table : dict
        The raw table ({} gives every default).
    base : str or Path
        Folder that relative ``cl_file`` and ``grid_file`` paths are resolved against.
    where : str
        The file, for messages.

    Returns
    -------
    CmbConfig
    """
    base = Path(base)
    top = {k: v for k, v in table.items() if k not in _SUBTABLES}
    cfg = build(CmbConfig, top, "cmb", where)
    circ = table.get("circular", {})
    require(
        not (isinstance(circ, dict) and ("r" in circ or "eps_deg" in circ)),
        "cmb.circular takes sigma_arcmin, x0, y0 only (no r, eps_deg)",
    )
    real = build(RealisticBeam, table.get("realistic", {}), "cmb.realistic", where)
    require(
        real.kind in REALISTIC_KINDS,
        f"cmb.realistic.kind = {real.kind!r}: choose 'physical_optics' (with grid_file, a "
        "physical-optics TOML) or 'standin'",
    )
    if real.kind == "physical_optics":
        require(
            bool(real.grid_file),
            "cmb.realistic.grid_file is required for kind = 'physical_optics'",
        )
        real = dataclasses.replace(real, grid_file=_resolve(real.grid_file, base))
    return dataclasses.replace(
        cfg,
        cl_file=_resolve(cfg.cl_file, base) if cfg.cl_file else "",
        scan=build(CmbScan, table.get("scan", {}), "cmb.scan", where),
        circular=dataclasses.replace(
            CIRCULAR_FIT, **given(GaussianFit, circ, "cmb.circular", where)
        ),
        elliptical=build(GaussianFit, table.get("elliptical", {}), "cmb.elliptical", where),
        realistic=real,
    )


def read_cmb_config(path: str | Path) -> tuple[CmbConfig, str]:
    """The validated ``[cmb]`` table of a scenario TOML and the file's text.

    Other tables of the scenario are left to their own readers; a file without a
    ``[cmb]`` table gives every default.

    Parameters
    ----------
    path : str or Path
        The scenario TOML.

    Returns
    -------
    tuple of (CmbConfig, str)
    """
    p = Path(path)
    raw, text = read_extension_table(p, "cmb")
    return parse_cmb(raw, base=p.parent, where=str(p)), text


def read_fits(path: str | Path) -> dict[str, dict]:
    """Fitted Gaussians from a JSON file: ``{"circular": {...}, "elliptical": {...}}``.

    Each object takes the keys of :class:`GaussianFit` (sigma_arcmin, r, eps_deg, x0, y0);
    missing ones keep their values.

    Parameters
    ----------
    path : str or Path
        The JSON file.

    Returns
    -------
    dict
        Beam name -> the typed keys it gives.
    """
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"fit file not found: {p}")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"fit file {p} is not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ScenarioError(f"fit file {p} must hold a JSON object")
    out = {}
    for name, table in doc.items():
        if name not in ("circular", "elliptical"):
            raise ScenarioError(f"fit file {p}: unknown entry {name!r} (circular, elliptical)")
        if not isinstance(table, dict):
            raise ScenarioError(f"fit file {p}: {name!r} must be an object")
        out[name] = given(GaussianFit, table, name, str(p))
    return out


def with_fits(cfg: CmbConfig, fits: dict[str, dict]) -> CmbConfig:
    """``cfg`` with the Gaussians of :func:`read_fits` merged over its own.

    Parameters
    ----------
    cfg : CmbConfig
        The configuration.
    fits : dict
        Beam name ("circular", "elliptical") -> the keys to replace.

    Returns
    -------
    CmbConfig
    """
    return dataclasses.replace(
        cfg, **{name: dataclasses.replace(getattr(cfg, name), **kw) for name, kw in fits.items()}
    )


def check_beam_names(names) -> tuple[str, ...]:
    """The beam names as a tuple, or a ScenarioError unless distinct and among BEAM_NAMES.

    Parameters
    ----------
    names : iterable of str
        The beams to convolve.

    Returns
    -------
    tuple of str
    """
    names = tuple(names)
    bad = [n for n in names if n not in BEAM_NAMES]
    if bad or not names or len(set(names)) != len(names):
        raise ScenarioError(
            f"beams {', '.join(names) or '(none)'}: give distinct names among "
            f"{', '.join(BEAM_NAMES)}"
        )
    return names
