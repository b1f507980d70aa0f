"""The beam model kinds: their names, grammar, families and labels, written once.

Every model kind beaminfer fits is one of

- ``"elliptical"``: the elliptical Gaussian of Eq. 1 (sigma, r, epsilon, centroid);
- ``"circular"``: its r = 1 case (sigma, centroid);
- ``"hermite<n>"``, n = :data:`MIN_ORDER` ... :data:`MAX_ORDER`: the elliptical Gaussian
  times a Gauss-Hermite series of orders 3 ... n (:mod:`beaminfer.beams.shapelets`);
- ``"hermite<n>w"``: the same with a free radial wing profile
  (:mod:`beaminfer.beams.wings`).

``"auto"`` is not a kind but a choice offered by the commands that select a model by
PSIS-LOO (``beaminfer run``, ``campaign``): :func:`choices` adds it where asked.

Nothing else in the package spells these names or the ``hermite<n>[w]`` grammar: the
CLI's choices, the API, the models, the window, the validation truth and the report ask
this module (a test greps the package for the literals).

>>> parse("hermite6w")
BeamKind(name='hermite6w', family='hermite', order=6, wings=True)
>>> order_of("elliptical"), has_wings("hermite4")
(0, False)
"""

from __future__ import annotations

import re
from typing import NamedTuple

from beaminfer.errors import BeamInferError

#: The Gaussian kinds (Eq. 1 and its circular case).
GAUSSIAN_KINDS = ("elliptical", "circular")
#: Lowest Gauss-Hermite order in the series (0, 1, 2 are the Gaussian's own parameters).
MIN_ORDER = 3
#: Highest Gauss-Hermite order offered.
MAX_ORDER = 8
#: ``hermite3`` ... ``hermite8``.
HERMITE_KINDS = tuple(f"hermite{n}" for n in range(MIN_ORDER, MAX_ORDER + 1))
#: ``hermite3w`` ... ``hermite8w``: the Gauss-Hermite kinds with the radial wing profile.
WING_KINDS = tuple(f"{kind}w" for kind in HERMITE_KINDS)
#: Every model kind, simplest first.
KINDS = GAUSSIAN_KINDS + HERMITE_KINDS + WING_KINDS
#: The choice that lets PSIS-LOO pick the kind.
AUTO = "auto"

_GRAMMAR = re.compile(r"hermite(\d+)(w?)")

#: Short human labels of the families.
FAMILY_LABELS = {
    "elliptical": "elliptical Gaussian (Eq. 1)",
    "circular": "circular Gaussian",
    "hermite": "Gauss-Hermite series",
}


class BeamKind(NamedTuple):
    """A parsed model kind.

    Attributes
    ----------
    name : str
        The kind as written (``"hermite6w"``).
    family : {"elliptical", "circular", "hermite"}
        The beam family.
    order : int
        The Gauss-Hermite order n (0 for a Gaussian kind).
    wings : bool
        Whether it carries the radial wing profile.
    """

    name: str
    family: str
    order: int
    wings: bool


def parse(kind: str) -> BeamKind:
    """The family, order and wings of a model kind, or a :class:`BeamInferError`.

    Parameters
    ----------
    kind : str
        A model kind (:data:`KINDS`).

    Returns
    -------
    BeamKind
        Its parsed form.

    Raises
    ------
    BeamInferError
        For a name that is not a kind (``"hermite9"``, ``"gaussian"``), naming the kinds.
    """
    if kind in GAUSSIAN_KINDS:
        return BeamKind(kind, kind, 0, False)
    m = _GRAMMAR.fullmatch(str(kind))
    if m and MIN_ORDER <= int(m.group(1)) <= MAX_ORDER:
        return BeamKind(kind, "hermite", int(m.group(1)), bool(m.group(2)))
    raise BeamInferError(f"unknown beam model {kind!r}: choose one of {describe_kinds()}")


def is_kind(kind) -> bool:
    """Whether ``kind`` names a model kind of :data:`KINDS`."""
    return kind in KINDS


def order_of(kind: str) -> int:
    """The Gauss-Hermite order n of a model kind (0 for a Gaussian kind or an unknown name).

    Parameters
    ----------
    kind : str
        A model name (``"elliptical"``, ``"hermite4"``, ``"hermite6w"`` ...).

    Returns
    -------
    int
        n of ``hermite<n>`` or ``hermite<n>w``, else 0.
    """
    m = _GRAMMAR.fullmatch(str(kind))
    return int(m.group(1)) if m else 0


def has_wings(kind: str) -> bool:
    """Whether a model kind carries the radial wing profile (``hermite<n>w``)."""
    m = _GRAMMAR.fullmatch(str(kind))
    return bool(m and m.group(2))


def hermite_kind(order: int, wings: bool = False) -> str:
    """The name of the Gauss-Hermite kind of an order (``hermite_kind(6, True)`` = hermite6w).

    Parameters
    ----------
    order : int
        The order n, :data:`MIN_ORDER` ... :data:`MAX_ORDER`.
    wings : bool
        With the radial wing profile.

    Returns
    -------
    str
        The kind.
    """
    if not MIN_ORDER <= int(order) <= MAX_ORDER:
        raise BeamInferError(
            f"a Gauss-Hermite order must be {MIN_ORDER} ... {MAX_ORDER}, got {order}"
        )
    return f"hermite{int(order)}{'w' if wings else ''}"


def choices(*, auto: bool = False, hermite: bool = True, wings: bool = True) -> tuple[str, ...]:
    """The model kinds a command offers.

    Parameters
    ----------
    auto : bool
        Add :data:`AUTO` (selection by PSIS-LOO) at the end.
    hermite : bool
        Include the ``hermite<n>`` kinds.
    wings : bool
        Include the ``hermite<n>w`` kinds (with ``hermite``).

    Returns
    -------
    tuple of str
        The choices, simplest first.
    """
    out = GAUSSIAN_KINDS
    if hermite:
        out = out + HERMITE_KINDS + (WING_KINDS if wings else ())
    return out + ((AUTO,) if auto else ())


def describe_kinds() -> str:
    """The kinds in one short phrase for messages and help texts."""
    return (
        f"{', '.join(GAUSSIAN_KINDS)}, hermite{MIN_ORDER} ... hermite{MAX_ORDER} "
        f"or hermite{MIN_ORDER}w ... hermite{MAX_ORDER}w"
    )


def label(kind: str) -> str:
    """A human label of a model kind (``"Gauss-Hermite series, order 6, with wings"``)."""
    k = parse(kind)
    if k.family != "hermite":
        return FAMILY_LABELS[k.family]
    return f"{FAMILY_LABELS['hermite']}, order {k.order}" + (", with wings" if k.wings else "")


__all__ = [
    "AUTO",
    "FAMILY_LABELS",
    "GAUSSIAN_KINDS",
    "HERMITE_KINDS",
    "KINDS",
    "MAX_ORDER",
    "MIN_ORDER",
    "WING_KINDS",
    "BeamKind",
    "choices",
    "describe_kinds",
    "has_wings",
    "hermite_kind",
    "is_kind",
    "label",
    "order_of",
    "parse",
]
