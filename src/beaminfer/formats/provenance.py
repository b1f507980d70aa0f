"""Provenance carried by every product: package version, input checksums, embedded scenario.

A simulated TOD embeds its whole scenario text in the attribute
:data:`SCENARIO_ATTR`; posteriors copy it. This module is the one place that
names that attribute and the one record of a product's input files.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping

from beaminfer import __version__
from beaminfer.formats.files import sha256_file

#: The attribute holding the scenario text of a simulated TOD (and of its posterior).
SCENARIO_ATTR = "scenario_toml"
#: The key every product records the package version under.
VERSION_KEY = "beaminfer_version"


def version_record() -> dict:
    """The version stamp that opens every JSON product.

    Returns
    -------
    dict
        ``{"beaminfer_version": <this package's version>}``.
    """
    return {VERSION_KEY: __version__}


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
