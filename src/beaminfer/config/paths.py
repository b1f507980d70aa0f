"""Relative file paths in a scenario, anchored to the scenario's own folder.

A scenario names files relative to its folder (``beam.grid_file = "beams/x.toml"``). Its
text travels without that folder: into the run folder (``scenario.toml``), into every TOD
(the ``scenario_toml`` attribute), into a validation ensemble's configuration and a
campaign's, and into worker processes started elsewhere. :func:`anchor_paths` rewrites
each relative path of :data:`PATH_KEYS` in the text as an absolute one, so that every copy
names the same files wherever it is read. The rest of the text (comments, layout, other
values) is left as written.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

from beaminfer.config.schema import parse_toml
from beaminfer.errors import ScenarioError

__all__ = ["PATH_KEYS", "anchor_paths", "is_kernel_name", "relative_paths"]

#: Dotted keys of a scenario whose string value names a file; ``mission.ephemeris`` is a
#: path unless it is "builtin" or a JPL DE name (:func:`is_kernel_name`).
PATH_KEYS = (
    "beam.grid_file",
    "mission.ephemeris",
    "mission.spacecraft_ephemeris",
    "mission.planet_table",
    "cmb.cl_file",
    "cmb.realistic.grid_file",
    "straylight.pattern.file",
)
#: values of a path key that name no file
NOT_PATHS = {"mission.ephemeris": ("builtin",)}

#: A JPL DE kernel named, not a path: "de421", "DE440s", ...
_KERNEL_NAME = re.compile(r"^de\d{3}[a-z]?$", re.IGNORECASE)


def is_kernel_name(value: str) -> bool:
    """Whether ``mission.ephemeris`` names a JPL DE kernel ("de421") rather than a file."""
    return bool(_KERNEL_NAME.match(str(value)))


# a one-line TOML string: basic "..." (with escapes) or literal '...'
_STRING = r"(\"(?:[^\"\\\n]|\\.)*\"|'[^'\n]*')"


def _get(doc: dict, dotted: str):
    node = doc
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def relative_paths(doc: dict) -> dict[str, str]:
    """The path keys of a parsed scenario whose value is a relative path.

    Parameters
    ----------
    doc : dict
        The parsed TOML document.

    Returns
    -------
    dict
        Dotted key -> its relative path, for every key of :data:`PATH_KEYS` that holds one.
    """
    out = {}
    for key in PATH_KEYS:
        value = _get(doc, key)
        if not isinstance(value, str) or not value or value in NOT_PATHS.get(key, ()):
            continue
        if key == "mission.ephemeris" and is_kernel_name(value):
            continue
        if not Path(value).expanduser().is_absolute():
            out[key] = value
    return out


def _literal_value(literal: str):
    return parse_toml(f"x = {literal}\n", "<literal>")["x"]


def anchor_paths(text: str, base_dir, where: str = "<string>") -> str:
    """``text`` with every relative path of :data:`PATH_KEYS` made absolute under ``base_dir``.

    Parameters
    ----------
    text : str
        Scenario TOML text.
    base_dir : path-like
        The folder the relative paths are relative to (the scenario file's).
    where : str
        Names the text in error messages.

    Returns
    -------
    str
        The text, unchanged where it names no relative path; each relative path value
        otherwise replaced by the absolute path as a TOML basic string.

    Raises
    ------
    ScenarioError
        The text is not TOML, or a relative path is written in a form that cannot be
        rewritten in place (a multi-line string).
    """
    doc = parse_toml(text, where)
    rel = relative_paths(doc)
    if not rel:
        return text
    base = Path(base_dir).expanduser().resolve()
    new_of = {v: str((base / Path(v).expanduser()).resolve()) for v in rel.values()}
    names = sorted({key.rsplit(".", 1)[1] for key in rel})
    pattern = re.compile(rf"(?<![\w\-])({'|'.join(map(re.escape, names))})(\s*=\s*){_STRING}")

    def swap(m: re.Match) -> str:
        line_start = m.string.rfind("\n", 0, m.start()) + 1
        if "#" in re.sub(_STRING, "", m.string[line_start : m.start()]):
            return m.group(0)  # inside a comment
        value = _literal_value(m.group(3))
        if value not in new_of:
            return m.group(0)
        return m.group(1) + m.group(2) + json.dumps(new_of[value], ensure_ascii=False)

    out = pattern.sub(swap, text)
    anchored = parse_toml(out, where)
    expected = copy.deepcopy(doc)
    for key, value in rel.items():
        *parents, last = key.split(".")
        node = expected
        for part in parents:
            node = node[part]
        node[last] = new_of[value]
    if anchored != expected:
        for key, value in rel.items():
            if _get(anchored, key) == new_of[value]:
                continue
            raise ScenarioError(
                f"{where}: {key} = {value!r}: write this relative path as a one-line string "
                f'(key = "path") so that it can be resolved against the scenario\'s folder, '
                "or give an absolute path"
            )
        raise ScenarioError(
            f"{where}: the relative paths {sorted(rel)} could not be anchored to the "
            "scenario's folder without changing another value; give absolute paths"
        )
    return out
