"""HTML cells and tables of the run report: rounded text, exact values in ``data-value``.

Every table is wrapped in a ``div.scroll`` (scrolls sideways inside the page
instead of running off its right edge); text cells are left-aligned, numbers
right-aligned.
"""

from __future__ import annotations

import html
import math

import numpy as np


def fmt(v, digits: int = 6) -> str:
    """A value as short HTML text (``—`` for None, ``nan`` for a non-finite float).

    Parameters
    ----------
    v : object
        The value.
    digits : int
        Significant digits of a float.

    Returns
    -------
    str
        The escaped text.
    """
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return "nan" if not np.isfinite(v) else f"{float(v):.{digits}g}"
    return html.escape(str(v))


def is_number(v) -> bool:
    """Whether ``v`` is an int or float (not a bool)."""
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)


def td(v, *, scale: float = 1.0, digits: int = 6, cls: str = "", text: str | None = None) -> str:
    """A table cell: numbers carry their exact value in ``data-value``.

    Parameters
    ----------
    v : object
        The value.
    scale : float
        Shown as ``v * scale`` (``data-value`` stays ``v``).
    digits : int
        Significant digits shown.
    cls : str
        CSS class (``good``, ``bad``); text cells also get ``text``.
    text : str, optional
        The shown HTML instead of the rounded value.

    Returns
    -------
    str
        ``<td ...>...</td>``.
    """
    if is_number(v):
        c = f' class="{cls}"' if cls else ""
        shown = fmt(float(v) * scale if scale != 1.0 else v, digits) if text is None else text
        return f'<td{c} data-value="{float(v)!r}">{shown}</td>'
    c = f' class="text {cls}"' if cls else ' class="text"'
    return f"<td{c}>{fmt(v, digits) if text is None else text}</td>"


def table(header, rows, table_id: str = "", cls: str = "") -> str:
    """An HTML table in a sideways-scrolling ``div``.

    Parameters
    ----------
    header : sequence of str
        Column headings (HTML); the first is left-aligned.
    rows : sequence of str
        The ``<tr>`` rows.
    table_id : str
        The table's HTML id.
    cls : str
        The table's CSS class.

    Returns
    -------
    str
        ``<div class="scroll"><table>...</table></div>``.
    """
    tid = f' id="{table_id}"' if table_id else ""
    tcls = f' class="{cls}"' if cls else ""
    head = "".join(f'<th class="{"name" if i == 0 else ""}">{h}</th>' for i, h in enumerate(header))
    return (
        f'<div class="scroll"><table{tid}{tcls}><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table></div>"
    )


def kv_table(pairs, table_id: str = "") -> str:
    """A two-column key/value table.

    Parameters
    ----------
    pairs : iterable of (str, object)
        Keys and values.
    table_id : str
        The table's HTML id.

    Returns
    -------
    str
        The table.
    """
    rows = [f'<tr><td class="name">{html.escape(str(k))}</td>{td(v)}</tr>' for k, v in pairs]
    return table(["key", "value"], rows, table_id, cls="kv")


def decimals_for(err: float, sig: int = 2) -> int:
    """Decimals that show ``err`` to ``sig`` significant digits (0 when ``err`` >= 10).

    Parameters
    ----------
    err : float
        An uncertainty.
    sig : int
        Its significant digits.

    Returns
    -------
    int
        Decimal places, 0 to 12.
    """
    if err is None or not math.isfinite(err) or err <= 0:
        return 4
    return int(min(12, max(0, sig - 1 - math.floor(math.log10(abs(err))))))


def with_error(value: float, err: float, unit: str = "") -> str:
    """``value ± err unit`` rounded to the error's second significant digit.

    Parameters
    ----------
    value, err : float
        A value and its 1-sigma error.
    unit : str
        Appended after a thin space (HTML).

    Returns
    -------
    str
        E.g. ``"14.008 ± 0.013 arcmin"``.
    """
    n = decimals_for(err)
    tail = f"&#8239;{unit}" if unit else ""
    return f"{value:.{n}f} ± {err:.{n}f}{tail}"


def interval(lo: float, hi: float, decimals: int) -> str:
    """``[lo, hi]`` with ``decimals`` places.

    Parameters
    ----------
    lo, hi : float
        The ends.
    decimals : int
        Decimal places.

    Returns
    -------
    str
        The text.
    """
    return f"[{lo:.{decimals}f}, {hi:.{decimals}f}]"


def interval_td(lo: float, hi: float, *, digits: int = 5, decimals: int | None = None) -> str:
    """A cell showing an interval; the ends exact in ``data-lo`` and ``data-hi``.

    Parameters
    ----------
    lo, hi : float
        The ends.
    digits : int
        Significant digits of each end (when ``decimals`` is None).
    decimals : int, optional
        Fixed decimal places instead.

    Returns
    -------
    str
        ``<td data-lo=... data-hi=...>[lo, hi]</td>``.
    """
    if decimals is None:
        text = f"[{fmt(float(lo), digits)}, {fmt(float(hi), digits)}]"
    else:
        text = interval(float(lo), float(hi), decimals)
    return f'<td data-lo="{float(lo)!r}" data-hi="{float(hi)!r}">{text}</td>'


def ranges(values) -> str:
    """Sorted integers as compact ranges, e.g. ``"3-7, 12"``; ``"none"`` when empty.

    Parameters
    ----------
    values : iterable of int
        The integers.

    Returns
    -------
    str
        The text.
    """
    xs = sorted({int(v) for v in values})
    if not xs:
        return "none"
    out, start, prev = [], xs[0], xs[0]
    for x in [*xs[1:], None]:
        if x is not None and x == prev + 1:
            prev = x
            continue
        out.append(str(start) if start == prev else f"{start}–{prev}")
        if x is not None:
            start = prev = x
    return ", ".join(out)
