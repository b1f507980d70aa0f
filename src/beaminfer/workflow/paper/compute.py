"""Simulate the paper scenarios, MAP-fit Table 2's rows, compare with the paper's values.

Each compared quantity is one row (a dict) of the output: which table, case, event and
parameter; the paper's value and error; ours; the difference in combined standard
deviations, ``(ours - paper) / sqrt(err_ours^2 + err_paper^2)``; our error over the
paper's; and a note. Table 1 (the inputs; no errors) is compared in per cent.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np

from beaminfer.config.scenario import load
from beaminfer.errors import BeamInferError
from beaminfer.infer.fit import fit_map
from beaminfer.infer.products import build_model
from beaminfer.simulate.mission import build_geometry
from beaminfer.simulate.run import simulate_transit
from beaminfer.simulate.transits import find_transits
from beaminfer.workflow.paper.tables import PARAMETERS, load_tables

#: a Table 2 row "differs" when one of its parameters is this many combined sd off
DIFFERS_SD = 3.0
#: a Table 1 r_k "differs" beyond this relative difference
DIFFERS_REL = 0.01
#: the Table 2 rows of ``--quick``: (case, event)
QUICK_ROWS = (("elliptical beam", "Jupiter I"),)


def simulate_events(path: Path, events) -> dict:
    """Simulate some transits of one scenario file, in memory.

    Parameters
    ----------
    path : Path
        The scenario file.
    events : iterable of (str, int)
        (planet, transit number) pairs to simulate.

    Returns
    -------
    dict
        ``(planet, transit) -> xarray.Dataset`` (the TOD ``beaminfer simulate`` writes).

    Raises
    ------
    BeamInferError
        A bad scenario, or a transit the mission does not have.
    """
    sc = load(path)
    geom = build_geometry(sc)
    h = math.radians(sc.scanning.patch_half_width_deg)
    out = {}
    for planet in sorted({p for p, _ in events}):
        found = find_transits(geom, planet, sc.beam.x_star, h)
        for p, k in sorted(events):
            if p != planet:
                continue
            if k > len(found):
                raise BeamInferError(f"{path.name}: {planet} has only {len(found)} transit(s)")
            out[(p, k)] = simulate_transit(sc, geom, planet, k, found[k - 1], sc.seed)
    return out


def _row(table, case, event, fit, param, unit, paper, paper_err, ours, ours_err, **extra):
    diff = rel = ratio = None
    if ours is not None and paper is not None:
        rel = (ours - paper) / abs(paper) if paper else None
        if paper_err is not None and ours_err is not None:
            diff = (ours - paper) / math.hypot(ours_err, paper_err)
            ratio = ours_err / paper_err if paper_err else None
    return {
        "table": table,
        "case": case,
        "event": event,
        "fit": fit,
        "parameter": param,
        "unit": unit,
        "paper": paper,
        "paper_error": paper_err,
        "ours": ours,
        "ours_error": ours_err,
        "diff_sd": diff,
        "rel_diff": rel,
        "error_ratio": ratio,
        "note": "",
        **extra,
    }


def table1_rows(entry: dict, tod) -> list[dict]:
    """Table 1's r_k of one event against the simulated TOD's true r_k (mK)."""
    ours = float(tod.attrs["true_r_k_mk"])
    row = _row("1", "input", entry["event"], "", "r_k", "mK", entry["r_k_mk"], None, ours, None)
    rel = row["rel_diff"]
    row["note"] = (
        f"differs by {100 * rel:+.2f} %; see docs/paper.md"
        if abs(rel) > DIFFERS_REL
        else f"within 1 % ({100 * rel:+.2f} %)"
    )
    return [row]


def _ours(key: str, params: dict, eps_unit: str):
    """Our value and error of one of Table 2's parameters, in the paper's unit."""
    name = {"eps": "eps_deg", "x_star_e2": "x_star", "y_star_e2": "y_star"}.get(key, key)
    if name not in params:
        return None, None
    v, e = params[name]["value"], params[name]["error"]
    if key == "r_k_mk":
        v, e = v[0], e[0]
    eps_scale = math.pi / 180 if eps_unit == "rad" else 1.0
    s = {"eps": eps_scale, "x_star_e2": 100.0, "y_star_e2": 100.0}.get(key, 1.0)
    return float(v) * s, float(e) * s


def table2_rows(entry: dict, tod) -> list[dict]:
    """One Table 2 row: MAP fit of its model to the TOD, each parameter against the paper.

    The note of the row's first line says which parameters differ by more than
    :data:`DIFFERS_SD` combined sd and the median of our errors over the paper's.
    """
    log = io.StringIO()
    with contextlib.redirect_stderr(log):  # the fit's one-line warnings go into the note
        fit = fit_map(build_model([tod], entry["fit"]), strict=False)
    unit_eps = entry.get("eps_unit", "rad")
    rows = []
    for key, label, unit in PARAMETERS:
        if key not in entry:
            continue
        paper, paper_err = entry[key]
        ours, ours_err = _ours(key, fit["params"], unit_eps)
        unit = unit_eps if key == "eps" else unit
        rows.append(
            _row(
                "2",
                entry["case"],
                entry["event"],
                entry["fit"],
                label,
                unit,
                paper,
                paper_err,
                ours,
                ours_err,
            )
        )
    # chi2/DOF: the sd of a chi2/DOF with DOF degrees of freedom is sqrt(2/DOF), for each
    sd = math.sqrt(2.0 / fit["dof"])
    rows.append(
        _row(
            "2",
            entry["case"],
            entry["event"],
            entry["fit"],
            "chi2/DOF",
            "-",
            entry["chi2_dof"],
            sd,
            fit["chi2_dof"],
            sd,
        )
    )
    off = [
        f"{r['parameter']} {r['diff_sd']:+.1f}"
        for r in rows
        if r["diff_sd"] is not None and abs(r["diff_sd"]) > DIFFERS_SD
    ]
    ratios = [r["error_ratio"] for r in rows[:-1] if r["error_ratio"]]
    parts = [f"differs by {', '.join(off)} sd; see docs/paper.md" if off else "agrees within 3 sd"]
    if ratios:
        parts.append(f"our errors / paper's: median {float(np.median(ratios)):.2f}")
    parts += [w.removeprefix("beaminfer: warning: ") for w in log.getvalue().splitlines()]
    rows[0]["note"] = "; ".join(parts)
    return rows


def missing_rows(table: str, entry: dict, reason: str) -> list[dict]:
    """The placeholder of a row the package could not produce, with the reason."""
    row = _row(
        table,
        entry.get("case", "input"),
        entry["event"],
        entry.get("fit", ""),
        "",
        "",
        None,
        None,
        None,
        None,
    )
    row["note"] = f"not produced: {reason}"
    return [row]


def compare(models_dir, *, quick: bool = False, progress=print) -> list[dict]:
    """Every comparison row of Tables 1 and 2 (``quick``: Table 1 and one Table 2 row).

    Parameters
    ----------
    models_dir : path-like
        The folder of the paper scenarios (the repository's ``models/``).
    quick : bool
        Table 1 and only the rows of :data:`QUICK_ROWS` of Table 2.
    progress : callable
        Called with one line per simulated scenario and fitted row.

    Returns
    -------
    list of dict
        The rows (see :func:`_row`'s keys), Table 1 first, in the paper's order.
    """
    models_dir = Path(models_dir)
    if not models_dir.is_dir():
        raise BeamInferError(f"models folder not found: {models_dir} (use --models)")
    tabs = load_tables()
    t2 = [e for e in tabs["table2"] if not quick or (e["case"], e["event"]) in QUICK_ROWS]
    wanted: dict[str, set] = {}
    for e in [*tabs["table1"], *t2]:
        wanted.setdefault(e["scenario"], set()).add((e["planet"], e["transit"]))
    tods, failed = {}, {}
    for name, events in wanted.items():
        try:
            for key, ds in simulate_events(models_dir / name, events).items():
                tods[(name, *key)] = ds
            progress(f"simulated {name}: {len(events)} transit(s)")
        except BeamInferError as exc:
            failed[name] = str(exc)
    rows = []
    for table, entries, fn in (("1", tabs["table1"], table1_rows), ("2", t2, table2_rows)):
        for e in entries:
            tod = tods.get((e["scenario"], e["planet"], e["transit"]))
            if tod is None:
                rows += missing_rows(table, e, failed.get(e["scenario"], "no simulation"))
                continue
            try:
                rows += fn(e, tod)
            except BeamInferError as exc:
                rows += missing_rows(table, e, str(exc))
            if table == "2":
                progress(f"fitted {e['case']}, {e['event']} ({e['fit']})")
    return rows
