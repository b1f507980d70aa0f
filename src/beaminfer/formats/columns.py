"""The one validation layer of TOD columns: units, types, shapes, lengths, finiteness, times.

Every reader of time-ordered data (the transit TOD, :mod:`beaminfer.formats.tod`; the
external formats of :mod:`beaminfer.ingest`) passes its columns through these checks,
so a bad file is refused on one line naming the file, the column and the problem, and
a column in other units than the reader's is converted by its ``units`` attribute (or
refused when the unit is not one of the quantity's):

- :func:`unit_factor`: the factor from a ``units`` attribute to the reader's unit
  (distance in km, m or au; temperature in mK, K or uK; time in s, ms, min, h or d);
- :func:`column`: a numeric array of the expected shape and length, finite where it
  must be (the count of NaN/inf values named otherwise);
- :func:`sample_times`: finite, strictly increasing times (shuffled or repeated times
  are refused, naming the first offending sample);
- :func:`number`: a finite number (not a string) from an attribute, within bounds.
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.errors import TODError

#: One astronomical unit in km (IAU 2012).
AU_KM = 149_597_870.7

#: Units each quantity may come in, and the factor to the reader's unit (the first).
UNITS = {
    "distance_km": {"km": 1.0, "m": 1e-3, "au": AU_KM, "AU": AU_KM},
    "temperature_mk": {
        "mK": 1.0,
        "mK_RJ": 1.0,
        "K": 1e3,
        "K_RJ": 1e3,
        "uK": 1e-3,
        "uK_RJ": 1e-3,
        "µK": 1e-3,
    },
    "time_s": {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0, "d": 86400.0},
    "angle_rad": {"rad": 1.0, "deg": math.pi / 180.0},
}


def unit_factor(units, quantity: str, where: str, name: str) -> float:
    """The factor that turns values in ``units`` into ``quantity``'s unit.

    Parameters
    ----------
    units : str, bytes or None
        The column's ``units`` attribute; None or empty: already in the reader's unit.
    quantity : str
        A key of :data:`UNITS`.
    where, name : str
        The file and the column, for messages.

    Raises
    ------
    TODError
        A unit that is not one of the quantity's.
    """
    if units is None:
        return 1.0
    if isinstance(units, bytes):
        units = units.decode(errors="replace")
    text = str(units).strip()
    if not text:
        return 1.0
    table = UNITS[quantity]
    if text not in table:
        raise TODError(
            f"{where}: variable {name!r} has units {text!r}, not one of {', '.join(table)}"
        )
    return float(table[text])


def column(
    values,
    name: str,
    where: str,
    *,
    length: int | None = None,
    width: int | None = None,
    finite: bool = True,
) -> np.ndarray:
    """A numeric column as float, checked.

    Parameters
    ----------
    values : array_like
        The column.
    name, where : str
        Its name and its file, for messages.
    length : int, optional
        The number of samples it must have.
    width : int, optional
        A second dimension it must have (4 for a quaternion, 3 for a vector); None:
        one-dimensional.
    finite : bool
        Refuse NaN/inf values (their count is named).

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    TODError
        Strings or other non-numbers, a wrong shape or length, NaN/inf values.
    """
    arr = np.asarray(values)
    if arr.dtype.kind not in "biuf":
        raise TODError(f"{where}: variable {name!r} holds {arr.dtype.name} values, not numbers")
    shape = "(sample,)" if width is None else f"(sample, {width})"
    ndim = 1 if width is None else 2
    if arr.ndim != ndim or (width is not None and arr.shape[1] != width):
        raise TODError(f"{where}: variable {name!r} has shape {arr.shape}, expected {shape}")
    if length is not None and arr.shape[0] != length:
        raise TODError(
            f"{where}: variable {name!r} has {arr.shape[0]} samples, the others {length}"
        )
    arr = arr.astype(float)
    if finite:
        n_bad = int(np.sum(~np.isfinite(arr)))
        if n_bad:
            raise TODError(f"{where}: variable {name!r} has {n_bad} NaN/inf values")
    return arr


def sample_times(t, name: str, where: str) -> np.ndarray:
    """Finite, strictly increasing sample times (refuses shuffled or repeated times).

    Raises
    ------
    TODError
        No samples, NaN/inf times, or a time not after the one before it (named).
    """
    t = column(t, name, where)
    if t.size == 0:
        raise TODError(f"{where}: no samples")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "repeats" if step[bad[0]] == 0 else "goes back"
        raise TODError(
            f"{where}: variable {name!r} must increase strictly: sample {i} {what} "
            f"({float(t[i - 1])!r} then {float(t[i])!r}; {bad.size} such samples; sort and "
            "de-duplicate "
            "the samples first)"
        )
    return t


def number(
    value,
    name: str,
    where: str,
    *,
    minimum: float | None = None,
    strict: bool = True,
    maximum: float | None = None,
) -> float:
    """A finite number from an attribute (a numeric string is not a number).

    Parameters
    ----------
    value : object
        The attribute's value.
    name, where : str
        Its name and its file, for messages.
    minimum : float, optional
        It must be above (``strict``) or at least this.
    maximum : float, optional
        It must be at most this.

    Raises
    ------
    TODError
        A string, a non-number, NaN/inf, or out of bounds.
    """
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TODError(f"{where}: attribute {name!r} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise TODError(f"{where}: attribute {name!r} must be finite, got {value!r}")
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise TODError(
            f"{where}: attribute {name!r} must be {'>' if strict else '>='} {minimum:g}, got {x:g}"
        )
    if maximum is not None and x > maximum:
        raise TODError(f"{where}: attribute {name!r} must be <= {maximum:g}, got {x:g}")
    return x
