"""Provenance carried by every product: package version, input checksums, embedded scenario.

A simulated TOD embeds its whole scenario text in the attribute
:data:`SCENARIO_ATTR`; posteriors copy it. This module is the one place that
names that attribute and the one record of a product's input files.
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from collections.abc import Iterable, Mapping
from pathlib import Path

from beaminfer import __version__
from beaminfer.formats.files import sha256_file

#: The attribute holding the scenario text of a simulated TOD (and of its posterior).
SCENARIO_ATTR = "scenario_toml"
#: The key every product records the package version under.
VERSION_KEY = "beaminfer_version"


#: The keys of the git commit of a package installed from a checkout, and its dirtiness.
GIT_COMMIT_KEY = "git_commit"
GIT_DIRTY_KEY = "git_dirty"


def version_record() -> dict:
    """The version stamp that opens every JSON product.

    Returns
    -------
    dict
        ``{"beaminfer_version": <this package's version>}``, and where the package
        runs from a git checkout ``git_commit`` (the commit's hash) and ``git_dirty``
        (whether tracked files differ from it); without git, or outside a checkout,
        those keys are absent.
    """
    return {VERSION_KEY: __version__, **git_record()}


def version_attrs() -> dict:
    """:func:`version_record` as netCDF attributes (``git_dirty`` as 0 or 1).

    Returns
    -------
    dict
        Attributes a netCDF product carries.
    """
    return {k: int(v) if isinstance(v, bool) else v for k, v in version_record().items()}


@functools.lru_cache(maxsize=1)
def git_record() -> dict:
    """The git commit and dirtiness of the checkout this package runs from, else ``{}``.

    Never raises: no git, no checkout, a slow or failing git all give ``{}``.

    Returns
    -------
    dict
        ``{"git_commit": str, "git_dirty": bool}`` or ``{}``.
    """
    src = Path(__file__).resolve().parents[1]  # the beaminfer package folder
    top = next((d for d in src.parents if (d / ".git").exists()), None)
    if top is None:
        return {}

    def git(*args) -> str:
        return subprocess.run(
            ["git", "-C", str(top), *args],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()

    try:
        if Path(git("rev-parse", "--show-toplevel")).resolve() != top.resolve():
            return {}
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError, ValueError):
        return {}
    if len(commit) < 40:
        return {}
    return {GIT_COMMIT_KEY: commit, GIT_DIRTY_KEY: dirty}


def scenario_text(attrs: Mapping) -> str:
    """The scenario text embedded in a TOD's (or posterior's) attributes.

    Parameters
    ----------
    attrs : mapping
        The attributes of a TOD or posterior Dataset.

    Returns
    -------
    str
        The scenario TOML text, ``""`` when none is embedded.
    """
    return str(attrs.get(SCENARIO_ATTR, ""))


def sha256_text(text: str) -> str:
    """Hex SHA-256 of a text's UTF-8 bytes.

    Parameters
    ----------
    text : str
        The text to hash.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    return hashlib.sha256(text.encode()).hexdigest()


def inputs_record(transits: Iterable) -> list[dict]:
    """The input TODs of a product: path, SHA-256, simulation seed and scenario name.

    Parameters
    ----------
    transits : iterable of TransitData
        The transits a product was made from (each with ``path`` and ``attrs``).

    Returns
    -------
    list of dict
        One record per transit, in order.
    """
    return [
        {
            "path": t.path,
            "sha256": sha256_file(t.path),
            "seed": int(t.attrs.get("seed", -1)),
            "scenario": str(t.attrs.get("scenario_name", "")),
        }
        for t in transits
    ]
