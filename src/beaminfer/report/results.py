"""The run report's results: the headline, the T_b budget and the beam window sections.

Each reads its product (``budget.json``, ``budget.csv``, ``window.json``) through
the format layer and returns HTML; a missing product gives a one-line notice.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from beaminfer.constants import ESS_MIN, FWHM_PER_SIGMA, R_HAT_MAX
from beaminfer.formats.products import read_csv_rows, read_json
from beaminfer.report.cells import (
    decimals_for,
    fmt,
    interval,
    interval_td,
    kv_table,
    ranges,
    table,
    td,
    with_error,
)

#: The posterior predictive p-value is called consistent inside this range (two-sided 5 %).
PPC_P_RANGE = (0.025, 0.975)
#: The budget and window products the report reads.
BUDGET_JSON, BUDGET_CSV, BUDGET_PNG = "budget.json", "budget.csv", "budget_shares.png"
WINDOW_JSON, WINDOW_PNG = "window.json", "window.png"
#: The multipoles of the window table.
WINDOW_ELLS = (100, 300, 600)
#: The headline's beam parameters: name, label, unit, shown scale.
BEAM_PARAMS = (
    ("sigma_arcmin", "σ", "arcmin", 1.0),
    ("r", "r", "", 1.0),
    ("eps_deg", "ε", "deg", 1.0),
    ("x_star", "10² x*<sub>T</sub>", "", 100.0),
    ("y_star", "10² y*<sub>T</sub>", "", 100.0),
)


def img(png: bytes, alt: str, cls: str = "") -> str:
    """An ``<img>`` with the PNG embedded as base64 (the report stays one offline file).

    Parameters
    ----------
    png : bytes
        The PNG file's bytes.
    alt : str
        Its alternative text.
    cls : str
        Its CSS class.

    Returns
    -------
    str
        The element.
    """
    b64 = base64.b64encode(png).decode("ascii")
    c = f' class="{cls}"' if cls else ""
    return f'<img{c} alt="{html.escape(alt)}" src="data:image/png;base64,{b64}">'


def read_optional(path: Path) -> dict | None:
    """A JSON product, or None where it is absent.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    dict or None
        Its content.
    """
    return read_json(path) if path.exists() else None


def ppc_consistent(p_value: float) -> bool:
    """Whether the posterior predictive p-value lies inside :data:`PPC_P_RANGE`.

    Parameters
    ----------
    p_value : float
        P(chi2_rep >= chi2_obs).

    Returns
    -------
    bool
        True when the data look like the model's replicas.
    """
    return PPC_P_RANGE[0] <= float(p_value) <= PPC_P_RANGE[1]


def _tb_line(t: dict) -> str:
    tb = t["t_b_k"]
    n = decimals_for(tb["sd"])
    med = tb["median"]
    line = (
        f'<span class="tb" data-value="{float(med)!r}">T<sub>b</sub> = {med:.{n}f}&#8239;K</span>'
        f" ({html.escape(str(t['target']))}), 68 % {interval(*tb['ci68'], n)} K, "
        f"95 % {interval(*tb['ci95'], n)} K; ± {100 * t['relative_error']:.3g} %"
    )
    truth = t.get("truth_t_b_k")
    if truth is not None:
        inside = (
            "inside the 68 % interval"
            if t.get("truth_in_ci68")
            else "inside the 95 % interval"
            if t.get("truth_in_ci95")
            else "outside the 95 % interval"
        )
        cls = "good" if t.get("truth_in_ci95") else "bad"
        line += f'; input {fmt(truth)} K, <span class="{cls}">{inside}</span>'
    return line


def _beam_line(post: dict) -> str:
    parts = []
    for name, label, unit, scale in BEAM_PARAMS:
        p = post.get(name)
        if not p or p.get("mean") is None:
            continue
        parts.append(f"{label} = {with_error(p['mean'] * scale, p['sd'] * scale, unit)}")
        if name == "sigma_arcmin":
            fwhm = FWHM_PER_SIGMA * p["mean"]
            parts[-1] += f" (FWHM {fwhm:.{decimals_for(FWHM_PER_SIGMA * p['sd'])}f}&#8239;arcmin)"
    return "; ".join(parts)


def headline(
    post: dict,
    diag: dict,
    converged: bool,
    ppc: dict,
    budget: dict | None,
    window: dict | None,
) -> str:
    """The results at a glance: T_b, the beam, convergence and PPC verdicts, the window.

    Parameters
    ----------
    post : dict
        The summary's parameters (posterior mean and sd of each).
    diag : dict
        The summary's diagnostics.
    converged : bool
        The convergence verdict.
    ppc : dict
        The posterior predictive check.
    budget, window : dict or None
        ``budget.json`` and ``window.json``, where present.

    Returns
    -------
    str
        ``<section id="headline">``.
    """
    items = []
    if budget is not None:
        items += [f"<li>{_tb_line(t)}</li>" for t in budget.get("targets", [])]
    else:
        items.append('<li class="bad">T<sub>b</sub>: no budget in this run</li>')
    items.append(f"<li>Beam (posterior mean ± sd): {_beam_line(post)}</li>")
    bar = f"R-hat ≤ {R_HAT_MAX:g}, ESS ≥ {ESS_MIN:g}, no divergence"
    stats = (
        f"max R-hat {fmt(diag.get('max_r_hat'), 4)}, min ESS bulk "
        f"{fmt(diag.get('min_ess_bulk'), 4)} / tail {fmt(diag.get('min_ess_tail'), 4)}, "
        f"{fmt(diag.get('divergences'))} divergences"
    )
    verdict = (
        f'<span class="good">converged</span> ({bar}): {stats}'
        if converged
        else f'<span class="bad">NOT converged</span> by the bar {bar}: {stats}'
    )
    items.append(f'<li id="headline-convergence">Sampler: {verdict}</li>')
    p = ppc["p_value"]
    lo, hi = PPC_P_RANGE
    ok = ppc_consistent(p)
    pv = (
        f'<span class="good">consistent</span> (p = {p:.3g}, inside [{lo:g}, {hi:g}])'
        if ok
        else f'<span class="bad">in tension</span> (p = {p:.3g}, outside [{lo:g}, {hi:g}])'
    )
    items.append(f'<li id="headline-ppc">Posterior predictive check: {pv}</li>')
    if window is not None:
        at = window.get("at_l", {})
        errs = ", ".join(
            f"{100 * at[str(ell)]['frac_err_bl2']:.2g} % at l = {ell}"
            for ell in WINDOW_ELLS
            if str(ell) in at
        )
        reach = (
            f"= {window['bl2_floor']:g} at l = {window['l_bl2_floor']}"
            if window["l_bl2_floor"] is not None
            else f"still above {window['bl2_floor']:g} at l<sub>max</sub> = {window['lmax']}"
        )
        items.append(
            f"<li>Beam window: B<sub>l</sub><sup>2</sup> {reach}; fractional error of "
            f"B<sub>l</sub><sup>2</sup> {errs}</li>"
        )
    return (
        '<section id="headline" class="headline"><h2>Results at a glance</h2>'
        f"<ul>{''.join(items)}</ul></section>"
    )


def _tb_table(budget: dict) -> str:
    rows = []
    for t in budget["targets"]:
        tb = t["t_b_k"]
        n = decimals_for(tb["sd"])
        rows.append(
            f'<tr><td class="name">{html.escape(str(t["target"]))}</td>'
            + td(tb["median"], text=f"{tb['median']:.{n}f}")
            + interval_td(*tb["ci68"], decimals=n)
            + interval_td(*tb["ci95"], decimals=n)
            + td(tb["sd"], text=f"{tb['sd']:.{n}f}")
            + td(t["relative_error"], scale=100.0, digits=3)
            + td(t.get("truth_t_b_k"))
            + "</tr>"
        )
    head = ["target", "T_b median [K]", "68 %", "95 %", "sd [K]", "rel. error [%]", "input [K]"]
    return table(head, rows, "tb")


def _comparison_table(budget: dict) -> str:
    rows = []
    for t in budget["targets"]:
        for c in t.get("comparisons", []):
            rows.append(
                f'<tr><td class="name">{html.escape(str(t["target"]))}</td>'
                + td(c.get("label"))
                + td(c.get("t_b_k"))
                + td(c.get("error_k"))
                + td(c.get("difference_k"), digits=3)
                + td(c.get("n_sigma"), digits=3)
                + "</tr>"
            )
    if not rows:
        return ""
    head = ["target", "reference", "T_b [K]", "error [K]", "difference [K]", "difference [σ]"]
    return "<h3>Against published values</h3>" + table(head, rows, "tb-comparisons")


def _rows_table(t: dict, n: int) -> str:
    rows = []
    for r in t.get("rows", []):
        label = html.escape(str(r.get("label", r.get("source"))))
        if r.get("parent"):
            label = f'<span class="child">↳ {label}</span>'
        cls = "excluded" if r.get("excluded") else ""
        rows.append(
            f'<tr class="{cls}"><td class="name">{label}</td>'
            + td(r.get("input") or "")
            + td(r.get("share"), scale=100.0, digits=3)
            + td(r.get("sigma_pct"), digits=3)
            + td(r.get("sigma_k"), digits=3)
            + "</tr>"
        )
    head = ["source", "input", "share of var(ln T_b) [%]", "σ [%]", "σ [K]"]
    return table(head, rows, f"budget-rows-{n}")


def budget_section(d: Path) -> str:
    """The T_b section: T_b per target, the error budget by source, the figure, details.

    Parameters
    ----------
    d : Path
        The run directory (its ``budget.json``, ``budget.csv``, ``budget_shares.png``).

    Returns
    -------
    str
        HTML; a notice when the budget has not run.
    """
    budget = read_optional(d / BUDGET_JSON)
    if budget is None:  # a run directory whose budget step has not run
        return '<p class="bad">budget not available: no budget.json in this run.</p>'
    parts = [
        f"<p>{html.escape(str(budget.get('formula', '')))}. "
        f"{html.escape(str(budget.get('share_definition', '')))}.</p>",
        _tb_table(budget),
    ]
    for n, t in enumerate(budget["targets"]):
        parts.append(f"<h3>Error budget: {html.escape(str(t['target']))}</h3>")
        parts.append(_rows_table(t, n))
    parts.append(_comparison_table(budget))
    if (d / BUDGET_PNG).exists():
        parts.append(img((d / BUDGET_PNG).read_bytes(), "budget shares"))
    notes = budget.get("notes", [])
    if notes:
        parts.append("<ul>" + "".join(f"<li>{html.escape(str(x))}</li>" for x in notes) + "</ul>")
    opts = [(k, v) for k, v in budget.get("inputs", {}).items() if not isinstance(v, list | dict)]
    opts += [
        (k, ", ".join(map(str, v)))
        for k, v in budget.get("inputs", {}).items()
        if isinstance(v, list)
    ]
    parts.append(
        "<details><summary>budget settings</summary>"
        + kv_table(opts, "budget-settings")
        + "</details>"
    )
    if (d / BUDGET_CSV).exists():
        parts.append(
            f"<details><summary>every number of {BUDGET_CSV}</summary>"
            + csv_table(d / BUDGET_CSV, "budget-table")
            + "</details>"
        )
    return "".join(parts)


def csv_table(path, table_id: str) -> str:
    """A CSV product as an HTML table (numbers carry their exact value in ``data-value``).

    Parameters
    ----------
    path : path-like
        The CSV file.
    table_id : str
        The table's HTML id.

    Returns
    -------
    str
        The table, ``""`` for an empty file.
    """
    rows = read_csv_rows(path)
    if not rows:
        return ""

    def cell(i, v):
        try:
            return td(float(v)) if i else f'<td class="name">{html.escape(v)}</td>'
        except ValueError:
            return td(v)

    body = ["<tr>" + "".join(cell(i, v) for i, v in enumerate(r)) + "</tr>" for r in rows[1:]]
    return table(rows[0], body, table_id)


def _window_rows(window: dict) -> list[str]:
    at = window.get("at_l", {})
    floor = window["l_bl2_floor"]
    ells = sorted({*(x for x in WINDOW_ELLS if str(x) in at), *([] if floor is None else [floor])})
    rows = []
    for ell in ells:
        a = at.get(str(ell))
        if a is None:
            continue
        label = str(ell)
        if ell == floor:
            label += f" (B<sub>l</sub><sup>2</sup> = {window['bl2_floor']:g})"
        rows.append(
            f'<tr data-l="{ell}"><td class="name">{label}</td>'
            + td(a["bl2_median"], digits=5)
            + interval_td(*a["bl2_ci68"])
            + interval_td(*a["bl2_ci95"])
            + td(a["frac_err_bl2"], scale=100.0, digits=3)
            + "</tr>"
        )
    return rows


def _truth_check(truth: dict) -> str:
    if not truth or not truth.get("available"):
        src = html.escape(str((truth or {}).get("source", "not recorded")))
        return f"<p>Input beam unknown ({src}): no truth check.</p>"
    upto = truth["checked_up_to_l"]
    items = []
    for band in ("68", "95", "simultaneous_95"):
        if f"outside_{band}" not in truth:  # windows written before the simultaneous band
            continue
        miss = truth.get(f"outside_{band}", [])
        # B_l is one mode to ~99 %: the input lies outside the 68 % band at most l about
        # a third of the time; only a miss of the 95 % band is flagged
        cls = ("good" if not miss else "bad") if band != "68" else ""
        name = "simultaneous 95 %" if band == "simultaneous_95" else f"{band} %"
        items.append(
            f'<li data-band="{band}">outside the {name} band: '
            f'<span class="{cls}">{len(miss)} of {upto + 1}</span> multipoles '
            f"({ranges(miss)})</li>"
        )
    return (
        f'<div id="window-truth"><p>Truth check against the input beam '
        f"({html.escape(str(truth.get('source', '')))}), l = 0 to {upto}:</p>"
        f"<ul>{''.join(items)}</ul></div>"
    )


def window_section(d: Path) -> str:
    """The beam window section: B_l^2 table, eigenmodes, truth check, figure, files.

    Parameters
    ----------
    d : Path
        The run directory (its ``window.json`` and ``window.png``).

    Returns
    -------
    str
        HTML; a notice when the window step has not run.
    """
    window = read_optional(d / WINDOW_JSON)
    if window is None:
        return '<p class="bad">window function not available: no window.json in this run.</p>'
    s = window.get("settings", {})
    f_sl = s.get("sidelobe_fraction")
    fsl_text = (
        "main beam only"
        if f_sl is None
        else f"sidelobe fraction f_sl = {f_sl:g} ± {100 * (s.get('sidelobe_rel_error') or 0):g} %"
        " (as the budget)"
    )
    parts = [
        f"<p>B<sub>l</sub> of {window['n_draws']} posterior draws to l<sub>max</sub> = "
        f"{window['lmax']}, {html.escape(fsl_text)}; {html.escape(str(s.get('definition', '')))}."
        + (
            f" The median B<sub>l</sub><sup>2</sup> reaches {window['bl2_floor']:g} at "
            f'<b id="window-lfloor" data-value="{window["l_bl2_floor"]}">'
            f"l = {window['l_bl2_floor']}</b>.</p>"
            if window["l_bl2_floor"] is not None
            else f" The median B<sub>l</sub><sup>2</sup> is still above {window['bl2_floor']:g}"
            f' at <b id="window-lfloor" data-value="none">l<sub>max</sub></b>.</p>'
        ),
        table(
            ["l", "median B_l²", "68 %", "95 %", "fractional error [%]"],
            _window_rows(window),
            "window-table",
        ),
    ]
    stack = s.get("stacking")
    if stack:  # a mixture of alternative beam models (products.combine.stacking)
        weights = ", ".join(
            f"{m} {w:.3f}" for m, w in zip(stack["models"], stack["weights"], strict=True)
        )
        how = "by LOO stacking" if str(stack.get("weights_from", "")).startswith("LOO") else ""
        parts.insert(0, f'<p id="window-stacking">Model-averaged {how}: weights {weights}.</p>')
    env = s.get("envelope")
    if env:  # the run's window for --model auto (products.combine.envelope)
        parts.insert(
            0,
            '<p id="window-envelope">Envelope of the LOO-equivalent models\' windows: '
            f"{html.escape(', '.join(env['models']))} (bands: the lowest lower and highest "
            "upper edge of theirs; median and eigenmodes: their equal-weight mixture).</p>",
        )
    eig = window.get("eigenmodes", {})
    rows = [
        f'<tr><td class="name">{k}</td>' + td(w, digits=4) + td(f, scale=100.0, digits=4) + "</tr>"
        for k, (w, f) in enumerate(
            zip(eig.get("eigenvalues", []), eig.get("variance_fraction", []), strict=True), 1
        )
    ]
    parts.append("<h3>Eigenmodes of cov(B<sub>l</sub>)</h3>")
    parts.append(table(["mode", "eigenvalue", "share of variance [%]"], rows, "window-modes"))
    parts.append(_truth_check(window.get("truth")))
    if (d / WINDOW_PNG).exists():
        parts.append(img((d / WINDOW_PNG).read_bytes(), "beam window function", "narrow"))
    links = " · ".join(
        f'<a href="{html.escape(n)}">{html.escape(n)}</a>' for n in window.get("outputs", [])
    )
    parts.append(f'<p id="window-files">Files: {links}</p>')
    notes = window.get("notes", [])
    if notes:
        parts.append("<ul>" + "".join(f"<li>{html.escape(str(x))}</li>" for x in notes) + "</ul>")
    return "".join(parts)
