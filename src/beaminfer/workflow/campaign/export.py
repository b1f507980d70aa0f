"""Each detector's scenario as a TOML file, for ``beaminfer simulate`` (imported TODs).

:func:`detector_scenario_toml` writes the campaign scenario with one detector's
replacements (:func:`~beaminfer.workflow.campaign.detector.detector_overrides`) and the
detector's noise seed, so that ``beaminfer simulate NAME.toml --out TODS/NAME`` writes
the very TODs the campaign simulates in memory: a campaign with ``--tods TODS`` then
reads them and gives the same posterior. The text parses (``config.scenario.loads``)
to the detector's scenario.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_text_atomic
from beaminfer.formats.names import inside, safe_name
from beaminfer.workflow.campaign.detector import detector_overrides

#: TOML's top-level keys written before the tables.
_TOP_KEYS = ("name", "description", "seed")


def _value(v) -> str:
    """One TOML value: string, bool, int, float, list, or inline table."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise BeamInferError(f"a scenario value is not finite: {v!r}")
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    raise BeamInferError(f"cannot write {type(v).__name__} {v!r} as TOML")


def toml_text(raw: dict) -> str:
    """TOML text of a scenario-like dict: top-level keys, then one table per section.

    Parameters
    ----------
    raw : dict
        Top-level scalars and ``{section: {key: value}}`` tables (a table's values may
        be inline tables, e.g. ``targets.t_b_k``).

    Returns
    -------
    str
        The text (floats written with ``repr``: read back exactly).
    """
    lines = [f"{k} = {_value(raw[k])}" for k in _TOP_KEYS if k in raw]
    for k, v in raw.items():
        if k not in _TOP_KEYS and not isinstance(v, dict):
            lines.append(f"{k} = {_value(v)}")
    for k, v in raw.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def detector_scenario_toml(cfg, det) -> str:
    """The scenario TOML of one detector of a campaign, with its noise seed.

    Parameters
    ----------
    cfg : CampaignConfig
        The campaign (its scenario, patch factor, noise choice and seed).
    det : Detector
        The detector.

    Returns
    -------
    str
        Scenario text: ``beaminfer simulate`` of it writes the TODs the campaign
        simulates for ``det``.
    """
    raw = tomllib.loads(cfg.scenario_toml)
    changes = detector_overrides(
        cfg.scenario, det, patch_sigmas=cfg.patch_sigmas, one_over_f=cfg.noise != "white"
    )
    for section, values in changes.items():
        raw.setdefault(section, {}).update(values)
    base = str(raw.get("name", "campaign"))
    raw["name"] = f"{base}_{det.name}"
    raw["description"] = (
        f"detector {det.name} ({det.channel}) of campaign scenario {base}: "
        "written by beaminfer campaign --write-scenarios"
    )
    raw["seed"] = cfg.detector_seed(det.name, 0)
    return toml_text(raw)


def write_detector_scenarios(cfg, out_dir) -> list[Path]:
    """Write ``out_dir/NAME.toml`` for every detector of the campaign (atomically).

    Parameters
    ----------
    cfg : CampaignConfig
        The campaign.
    out_dir : path-like
        The folder (created).

    Returns
    -------
    list of Path
        The files written, in plane order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        write_text_atomic(
            inside(out, out / f"{safe_name(d.name, 'detector name')}.toml"),
            detector_scenario_toml(cfg, d),
        )
        for d in cfg.focal_plane.detectors
    ]
