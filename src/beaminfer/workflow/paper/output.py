"""``paper.csv``, ``paper.html`` and ``paper.json``: the comparison rows, written atomically."""

from __future__ import annotations

import csv
import datetime as dt
import html
import io
import json
from pathlib import Path

from beaminfer.formats.files import atomic_group
from beaminfer.formats.products import jsonable
from beaminfer.formats.provenance import version_record

#: the CSV's columns, in order
COLUMNS = (
    "table", "case", "event", "fit", "parameter", "unit", "paper", "paper_error", "ours",
    "ours_error", "diff_sd", "rel_diff", "error_ratio", "note",
)  # fmt: skip
#: the three outputs, in the order :func:`write_outputs` returns them
NAMES = ("paper.html", "paper.csv", "paper.json")


def _fmt(v, digits: int = 5) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def to_csv(rows: list[dict]) -> str:
    """The rows as CSV text, one line per compared quantity."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_fmt(r[c], 8) for c in COLUMNS])
    return buf.getvalue()


def to_html(rows: list[dict], header: dict) -> str:
    """The rows as one self-contained HTML page, Table 1 then Table 2."""
    e = html.escape
    out = [
        "<!doctype html><html><head><meta charset='utf-8'><title>beaminfer paper</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:80em}"
        "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #ccc;"
        "padding:2px 6px;text-align:right}td.l,th.l{text-align:left}"
        "tr.off td{background:#fde8e8}</style></head><body>",
        "<h1>Burigana et al. (2000), Tables 1 and 2, against beaminfer</h1>",
        f"<p>{e(header['generated'])}; beaminfer {e(str(header['beaminfer_version']))}"
        + (f", git {e(header['git_commit'][:12])}" if header.get("git_commit") else "")
        + f"; models: {e(header['models'])}{' (--quick)' if header['quick'] else ''}. "
        "diff = (ours - paper) / sqrt(err_ours<sup>2</sup> + err_paper<sup>2</sup>); "
        "see docs/paper.md.</p>",
    ]
    titles = {"1": "Table 1: input r_k (mK)", "2": "Table 2: MAP fits"}
    for table in ("1", "2"):
        sel = [r for r in rows if r["table"] == table]
        out.append(f"<h2>{titles[table]}</h2><table><tr>")
        cols = (
            "case",
            "event",
            "fit",
            "parameter",
            "unit",
            "paper",
            "paper_error",
            "ours",
            "ours_error",
            "diff_sd" if table == "2" else "rel_diff",
            "error_ratio",
            "note",
        )
        left = {"case", "event", "fit", "parameter", "unit", "note"}
        out.append("".join(f"<th class='{'l' if c in left else ''}'>{c}</th>" for c in cols))
        out.append("</tr>")
        for r in sel:
            off = "differs" in r["note"] or "not produced" in r["note"]
            out.append(f"<tr class='{'off' if off else ''}'>")
            for c in cols:
                v = r[c]
                text = f"{100 * v:+.2f} %" if c == "rel_diff" and v is not None else _fmt(v)
                out.append(f"<td class='{'l' if c in left else ''}'>{e(text)}</td>")
            out.append("</tr>")
        out.append("</table>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_outputs(out_dir, rows: list[dict], *, models: str, quick: bool, force: bool):
    """Write ``paper.html``, ``paper.csv`` and ``paper.json`` (all or none).

    Parameters
    ----------
    out_dir : path-like
        The output folder (created).
    rows : list of dict
        :func:`~beaminfer.workflow.paper.compute.compare`'s rows.
    models : str
        The models folder used (recorded).
    quick : bool
        Whether this was a ``--quick`` run (recorded).
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    list of Path
        The three files, in the order of :data:`NAMES`.
    """
    out_dir = Path(out_dir)
    header = {
        **version_record(),
        "generated": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "models": str(models),
        "quick": bool(quick),
    }
    paths = [out_dir / n for n in NAMES]
    texts = (to_html(rows, header), to_csv(rows))

    with atomic_group(paths, force=force) as tmps:
        for tmp, text in zip(tmps, texts, strict=False):
            tmp.write_text(text)
        tmps[2].write_text(json.dumps(jsonable({**header, "rows": rows}), indent=2) + "\n")
    return paths
