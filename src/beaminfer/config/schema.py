"""The one schema for every TOML table: typed frozen dataclasses, unknown keys refused.

A table is described by a frozen dataclass whose field defaults give both the default
value and the type (bool, int, float, str, tuple for a TOML array, dict for a
sub-table). :func:`build` turns a raw TOML table into that dataclass and raises
:class:`~beaminfer.errors.ScenarioError` naming the file and the key for an unknown key
or a value of the wrong type; :func:`require` states the physical checks. Used by the
scenario (``[mission]`` ... ``[priors]``), the commands' own tables (``[budget]``,
``[cmb]``, ``[straylight]``) and the physical-optics beam files.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from beaminfer.errors import ScenarioError

T = TypeVar("T")


def parse_toml(text: str, where: str) -> dict:
    """Parse TOML text; a ScenarioError naming ``where`` if it is not valid TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from exc


def read_toml(path) -> tuple[dict, str]:
    """The parsed document and the text of a TOML file (ScenarioError if missing/invalid)."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: not a TOML text file (not UTF-8: {exc.reason})") from exc
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot be read ({exc.strerror})") from exc
    return parse_toml(text, str(p)), text


def reject_unknown(table: dict, known, where: str, section: str = "") -> None:
    """ScenarioError for the first key of ``table`` not in ``known``."""
    known = set(known)
    for key in table:
        if key not in known:
            name = f"{section}.{key}" if section else key
            raise ScenarioError(
                f"unknown key {name} in {where} (known: {', '.join(sorted(known))})"
            )


def field_default(f: dataclasses.Field) -> Any:
    """The default value of a dataclass field (calling its factory if it has one)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def coerce(key: str, default: Any, value: Any) -> Any:
    """``value`` checked against the type of ``default`` (ScenarioError naming ``key``)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ScenarioError(f"{key}: expected true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{key}: expected an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(f"{key}: must be finite, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ScenarioError(f"{key}: expected a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple):
            raise ScenarioError(f"{key}: expected a list, got {value!r}")
        return tuple(value)
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise ScenarioError(f"{key}: expected a table, got {value!r}")
        return dict(value)
    if default is None or default is dataclasses.MISSING:
        return value
    raise TypeError(f"{key}: no schema rule for a default of type {type(default).__name__}")


def build(cls: type[T], table: Any, section: str, where: str = "") -> T:
    """The dataclass ``cls`` from a raw TOML table, every key and type checked.

    Parameters
    ----------
    cls : type
        A dataclass whose field defaults define the table's keys and types.
    table : dict
        The raw table (``{}`` gives the defaults).
    section : str
        Its dotted name in the file, for messages (``"beam"``, ``"cmb.scan"``).
    where : str
        The file, for messages.
    """
    prefix = f"{where}: " if where else ""
    if not isinstance(table, dict):
        raise ScenarioError(f"{prefix}{section}: expected a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    reject_unknown(table, fields, where or "<table>", section)
    kwargs = {}
    for key, value in table.items():
        kwargs[key] = coerce(f"{prefix}{section}.{key}", field_default(fields[key]), value)
    missing = [
        n for n, f in fields.items() if n not in kwargs and field_default(f) is dataclasses.MISSING
    ]
    if missing:
        raise ScenarioError(f"{prefix}{section}: missing key(s) {', '.join(missing)}")
    return cls(**kwargs)


def require(condition: bool, message: str) -> None:
    """ScenarioError(``message``) unless ``condition`` holds: the physical checks."""
    if not condition:
        raise ScenarioError(message)
