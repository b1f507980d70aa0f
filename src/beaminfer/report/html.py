"""The run report: one static HTML file, figures embedded as base64 PNG, readable offline.

Every number in the report is read from the run directory's JSON products; each
table cell carries the exact value in ``data-value`` (the text is rounded).
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.beams.axes import axis_centred
from beaminfer.constants import ESS_MIN, R_HAT_MAX
from beaminfer.formats.diagnostics import converged
from beaminfer.formats.files import write_atomic, write_text_atomic
from beaminfer.formats.posterior import read_posterior
from beaminfer.formats.products import (
    MANIFEST,
    PPC,
    REPORT,
    SCENARIO_COPY,
    product_stem,
    read_json,
    read_map_model,
    sample_paths,
)
from beaminfer.instrument.beams import GaussianBeam
from beaminfer.report import plots
from beaminfer.report.beam_model import beam_model_section
from beaminfer.report.cells import fmt, kv_table, table, td
from beaminfer.report.results import (
    budget_section,
    csv_table,
    headline,
    img,
    read_optional,
    window_section,
)

SCALE = {"x_star": 100.0, "y_star": 100.0}  # shown x 1e2, as in the paper's Table 2
CSS = """
body{font-family:system-ui,sans-serif;max-width:1150px;margin:1em auto;padding:0 1em;color:#222;
line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ccc;margin-top:1.6em}
h3{font-size:1.05em;margin:1.1em 0 .3em}.lede{color:#555;margin-top:0}
.headline{background:#f5f8fc;border:1px solid #c9d6e6;border-radius:4px;padding:.2em 1em .5em}
.headline h2{border:0;margin:.4em 0 .2em;font-size:1.25em}
.headline ul{margin:.2em 0;padding-left:1.2em}
.headline li{margin:.25em 0}.tb{font-size:1.2em;font-weight:bold}
nav#toc h2{font-size:1.1em;border:0;margin:1em 0 .2em}
nav#toc ol{columns:3;margin:.2em 0;padding-left:1.4em}
.scroll{max-width:100%;overflow-x:auto}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.25em .55em;text-align:right;vertical-align:top}
th{background:#f2f2f2}td.name,th.name,td.text{text-align:left}
table.kv td.text{max-width:46em;overflow-wrap:anywhere}
.child{padding-left:1.2em;color:#444}tr.excluded td{color:#999}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}img.narrow{max-width:min(100%,720px)}
.bad{color:#b00020;font-weight:bold}.good{color:#1b7f3b}
pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:.85em}
details{margin:.5em 0}summary{cursor:pointer;color:#245}
"""
#: The report's sections, in order: (HTML id, table-of-contents title).
SECTIONS = (
    ("headline", "Results at a glance"),
    ("table", "Parameters (Table 2)"),
    ("budget", "Brightness temperature and its budget"),
    ("window", "Beam window function"),
    ("beam-model", "Beam model and model comparison"),
    ("maps", "Transit maps and beam contours"),
    ("corner", "Corner plot"),
    ("diagnostics", "Sampler diagnostics"),
    ("ppc", "Posterior predictive check"),
    ("provenance", "Scenario and provenance"),
    ("files", "Files"),
)


_fmt, _td, _table, _kv_table, _img = fmt, td, table, kv_table, img


def _same_branch(centre, *angles):
    """Axis angles (deg) moved by multiples of 180 deg to within 90 deg of ``centre``."""
    return tuple(None if a is None else float(axis_centred(a, float(centre))) for a in angles)


def parameter_rows(fit: dict, summary: dict, fisher: dict, truth: dict | None) -> list[dict]:
    """Table-2 rows: input, MAP +- Hessian error, posterior statistics, Fisher bound.

    epsilon's MAP and input are shown on the branch of its posterior's circular
    mean (the same axis, moved by 180 deg where needed), so that the columns compare.
    """
    rows = []
    for name, pe in fit["params"].items():
        vals = pe["value"] if isinstance(pe["value"], list) else [pe["value"]]
        errs = pe["error"] if isinstance(pe["error"], list) else [pe["error"]]
        fe = fisher["reported"][name]["error"]
        fe = fe if isinstance(fe, list) else [fe]
        for i, (v, e) in enumerate(zip(vals, errs, strict=True)):
            key = name if len(vals) == 1 and name != "r_k_mk" else f"{name}[{i}]"
            post = summary["parameters"].get(key) or summary["parameters"].get(name, {})
            tv = None
            if truth and name in truth:
                tv = truth[name][i] if isinstance(truth[name], list) else truth[name]
            if name == "eps_deg" and post.get("mean") is not None:
                v, tv = _same_branch(post["mean"], v, tv)
            rows.append(
                {
                    "parameter": key,
                    "name": name,
                    "input": tv,
                    "map": v,
                    "map_error": e,
                    "mean": post.get("mean"),
                    "sd": post.get("sd"),
                    "hdi_3%": post.get("hdi_3%"),
                    "hdi_97%": post.get("hdi_97%"),
                    "r_hat": post.get("r_hat"),
                    "ess_bulk": post.get("ess_bulk"),
                    "ess_tail": post.get("ess_tail"),
                    "fisher": fe[i],
                }
            )
    return rows


PARAM_COLUMNS = (
    ("input", "input"),
    ("map", "MAP"),
    ("map_error", "MAP error (Hessian)"),
    ("mean", "posterior mean"),
    ("sd", "posterior sd"),
    ("hdi_3%", "HDI 3%"),
    ("hdi_97%", "HDI 97%"),
    ("r_hat", "R-hat"),
    ("ess_bulk", "ESS bulk"),
    ("ess_tail", "ESS tail"),
    ("fisher", "Fisher bound"),
)
NO_SCALE = ("r_hat", "ess_bulk", "ess_tail")


def _param_table(rows) -> str:
    out = []
    for r in rows:
        scale = SCALE.get(r["name"], 1.0)
        label = r["parameter"] + (" ×10²" if scale != 1.0 else "")
        cells = [f'<td class="name">{html.escape(label)}</td>']
        for key, _ in PARAM_COLUMNS:
            cls = ""
            if key == "r_hat" and r[key] is not None:
                cls = "bad" if r[key] > R_HAT_MAX else "good"
            if key in ("ess_bulk", "ess_tail") and r[key] is not None:
                cls = "bad" if r[key] < ESS_MIN else "good"
            digits = 4 if key in NO_SCALE else 7
            cells.append(
                _td(r[key], scale=1.0 if key in NO_SCALE else scale, digits=digits, cls=cls)
            )
        out.append(f'<tr data-param="{html.escape(r["parameter"])}">{"".join(cells)}</tr>')
    return _table(["parameter", *(h for _, h in PARAM_COLUMNS)], out, "parameters")


def _flatten(obj, prefix=""):
    """(dotted key, scalar) pairs of a JSON object; lists of dicts are left to _json_tables."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _flatten(v, f"{prefix}{k}.")
    elif isinstance(obj, list):
        if obj and all(isinstance(v, dict) for v in obj):
            return
        if len(obj) <= 8 and all(not isinstance(v, dict | list) for v in obj):
            for i, v in enumerate(obj):
                yield f"{prefix[:-1]}[{i}]", v
    else:
        yield prefix[:-1], obj


def _record_lists(obj, prefix=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _record_lists(v, f"{prefix}{k}.")
    elif isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj):
        yield prefix[:-1], obj


def json_tables(obj, table_id: str) -> str:
    """Whatever a JSON product holds, as HTML tables: record lists, then the scalars."""
    parts = []
    for n, (name, recs) in enumerate(_record_lists(obj)):
        cols = list(dict.fromkeys(k for r in recs for k in r))
        rows = [
            "<tr>"
            + "".join(
                _td(r.get(c)) if i else f'<td class="name">{_fmt(r.get(c))}</td>'
                for i, c in enumerate(cols)
            )
            + "</tr>"
            for r in recs
        ]
        parts.append(f"<h3>{html.escape(name)}</h3>" + _table(cols, rows, f"{table_id}-{n}"))
    pairs = list(_flatten(obj))
    if pairs:
        parts.append(_kv_table(pairs, f"{table_id}-scalars"))
    return "".join(parts)


def _beam(sigma, r, eps, x, y):
    return GaussianBeam(float(sigma), max(float(r), 1.0), float(eps), float(x), float(y))


def shown_posterior(idata, post: dict):
    """The posterior as the figures show it: epsilon's draws on the summary's branch.

    epsilon is an axis angle (period 180 deg); draws wrapped into (-90, 90] split a
    posterior straddling +-90 deg in two. They are moved by multiples of 180 deg to
    within 90 deg of the summary's circular mean (unchanged otherwise).

    Parameters
    ----------
    idata : arviz.InferenceData
        The posterior.
    post : dict
        The summary's parameters (``eps_deg`` with its ``mean``).

    Returns
    -------
    arviz.InferenceData
        ``idata`` itself when nothing moves, else a copy with ``eps_deg`` centred.
    """
    centre = post.get("eps_deg", {}).get("mean")
    if "eps_deg" not in idata.posterior or centre is None:
        return idata
    eps = idata.posterior["eps_deg"]
    centred = axis_centred(eps.values, float(centre))
    if np.array_equal(centred, eps.values):
        return idata
    shown = idata.copy()
    shown.posterior["eps_deg"] = eps.copy(data=centred)
    return shown


def warning_lines(fit: dict, diag: dict) -> list[str]:
    """The checks' warnings of the fit and the posterior, each once.

    Parameters
    ----------
    fit : dict
        The fit product (its ``warnings``).
    diag : dict
        The summary's diagnostics (its ``warnings``).

    Returns
    -------
    list of str
        In order, without repeats.
    """
    out = []
    for line in [*fit.get("warnings", []), *diag.get("warnings", [])]:
        if line not in out:
            out.append(line)
    return out


def _figures(idata, transits, post: dict, truth: dict | None, ppc: dict) -> dict:
    """The report's figures as PNG bytes with their alt text, keyed by file stem."""
    figs: dict[str, tuple[bytes, str]] = {}
    idata = shown_posterior(idata, post)
    names = [v for v in plots.LABELS if v in idata.posterior]
    figs["trace"] = (plots.png_bytes(plots.trace_figure(idata, names)), "trace plots")
    figs["rank"] = (plots.png_bytes(plots.rank_figure(idata, names)), "rank plots")
    figs["energy"] = (plots.png_bytes(plots.energy_figure(idata)), "energy plot")
    cols, labels, truths = [], [], []
    for v in names:
        a = np.asarray(idata.posterior[v].values)
        a = a.reshape(a.shape[0] * a.shape[1], -1)
        for j in range(a.shape[1]):
            cols.append(a[:, j])
            labels.append(plots.LABELS[v] + (f"[{j}]" if a.shape[1] > 1 else ""))
            tv = truth.get(v) if truth else None
            truths.append(tv[j] if isinstance(tv, list) else tv)
    figs["corner"] = (
        plots.png_bytes(plots.corner_figure(np.column_stack(cols), labels, truths), dpi=70),
        "corner plot",
    )
    x0 = post["x_star"]["mean"]
    y0 = post["y_star"]["mean"]
    for i, t in enumerate(transits):
        half = 6.0 * post["sigma_arcmin"]["mean"]
        fig = plots.maps_figure(
            t["x_t"], t["y_t"], t["obs_mk"], t["model_mk"], t["sigma_mk"], x0, y0, half
        )
        figs[f"maps_{i}"] = (plots.png_bytes(fig), f"data, model, residual: {t['event']}")
    r_m = post.get("r", {}).get("mean", 1.0)
    e_m = post.get("eps_deg", {}).get("mean", 0.0)
    fit_beam = _beam(post["sigma_arcmin"]["mean"], r_m, e_m, x0, y0)
    true_beam = None
    if truth and all(k in truth for k in ("sigma_arcmin", "x_star", "y_star")):
        true_beam = _beam(
            truth["sigma_arcmin"],
            truth.get("r", 1.0),
            truth.get("eps_deg", 0.0),
            truth["x_star"],
            truth["y_star"],
        )
    figs["beam_contours"] = (
        plots.png_bytes(plots.beam_contours_figure(true_beam, fit_beam, x0, y0)),
        "beam contours",
    )
    figs["ppc"] = (
        plots.png_bytes(plots.ppc_figure(ppc["chi2_rep"], ppc["chi2_obs"], ppc["p_value"])),
        "posterior predictive check",
    )
    return figs


def build_report(run_dir, *, manifest: dict | None = None) -> list[Path]:
    """Write ``report.html`` and the PNG figures into ``run_dir`` from its products.

    Parameters
    ----------
    run_dir : path-like
        A run directory: its manifest, fit, summary, Fisher, posterior, MAP model and
        PPC products, and the budget's when present.
    manifest : dict or None
        The manifest, if already read.

    Returns
    -------
    list of Path
        The PNG figures, then ``report.html``.
    """
    d = Path(run_dir)
    manifest = manifest if manifest is not None else read_json(d / MANIFEST)
    settings = manifest["settings"]
    stem = manifest.get("beam_model", {}).get("stem") or product_stem(
        settings["model"], settings["pointing"], settings["smearing"]
    )
    sp = sample_paths(d, stem)
    fit, summary, fisher = (read_json(sp[k]) for k in ("fit", "summary_json", "fisher"))
    ppc = read_json(d / PPC)
    idata = read_posterior(sp["posterior"])
    transits, truth = read_map_model(sp["map_model"])
    rows = parameter_rows(fit, summary, fisher, truth)
    figs = _figures(idata, transits, summary["parameters"], truth, ppc)

    written = []
    for name, (png, _) in figs.items():
        p = d / f"{name}.png"
        write_atomic(p, lambda tmp, png=png: tmp.write_bytes(png), force=True)
        written.append(p)

    beam_html, beam_figs = beam_model_section(d, stem)
    for name, png in beam_figs.items():
        p = d / f"{name}.png"
        write_atomic(p, lambda tmp, png=png: tmp.write_bytes(png), force=True)
        written.append(p)
    budget_html = budget_section(d)
    window_html = window_section(d)

    diag = summary["diagnostics"]
    conv = converged(diag)
    prov = [
        ("beaminfer version (run)", manifest.get("beaminfer_version")),
        ("beaminfer version (report)", __version__),
        ("scenario", manifest.get("scenario_name")),
        ("description", manifest.get("scenario_description")),
        ("scenario file", manifest.get("scenario_source")),
        ("simulation seed", manifest.get("sim_seed")),
        ("sampler seed", summary.get("seed")),
        ("model", settings["model"]),
        ("beam model kept", manifest.get("beam_model", {}).get("selected")),
        ("pointing model", settings["pointing"]),
        ("smearing model", settings["smearing"]),
        ("noise model", fit.get("noise_line", "noise: white (independent samples)")),
        *[
            (label, value)  # runs made before these were recorded have neither
            for label, value in (
                ("MAP likelihood", fit.get("map_likelihood")),
                ("sampler likelihood", summary.get("likelihood")),
            )
            if value
        ],
        ("chains", summary.get("chains")),
        ("warmup / chain", summary.get("warmup")),
        ("draws / chain", summary.get("draws")),
        ("run created (UTC)", manifest.get("created")),
        ("run updated (UTC)", manifest.get("updated")),
        ("command", manifest.get("command")),
        ("platform", manifest.get("platform")),
        ("python", manifest.get("python")),
    ]
    fitstats = [
        ("chi2", fit["chi2"]),
        ("DOF", fit["dof"]),
        ("chi2/DOF", fit["chi2_dof"]),
        ("n_data", fit["n_data"]),
    ]
    diags = [
        ("divergences", diag["divergences"]),
        ("max R-hat", diag["max_r_hat"]),
        ("min ESS bulk", diag["min_ess_bulk"]),
        ("min ESS tail", diag["min_ess_tail"]),
    ] + [
        (k.replace("_s_", " [s] ").replace("_", " "), v)
        for k, v in summary.get("timing", {}).items()
    ]
    ppc_pairs = [
        ("posterior predictive p-value", ppc["p_value"]),
        ("draws", ppc["n_draws"]),
        ("mean chi2 observed", ppc["chi2_obs_mean"]),
        ("mean chi2 replicated", ppc["chi2_rep_mean"]),
        ("n_data", ppc["n_data"]),
    ]
    scen = d / SCENARIO_COPY
    scen_text = scen.read_text() if scen.exists() else ""
    maps = "".join(_img(png, alt) for k, (png, alt) in figs.items() if k.startswith("maps_"))
    bar = f"R-hat ≤ {R_HAT_MAX:g}, ESS ≥ {ESS_MIN:g}, no divergence"
    verdict = (
        f'<p class="good">converged: {bar}</p>'
        if conv
        else f'<p class="bad">NOT converged by the bar {bar}: '
        "sample longer (--draws, --warmup) before trusting the posterior</p>"
    )
    warned = "".join(
        f'<p class="bad warning">warning: {html.escape(w)}</p>' for w in warning_lines(fit, diag)
    )
    top = headline(
        summary["parameters"],
        diag,
        conv,
        ppc,
        read_optional(d / "budget.json"),
        read_optional(d / "window.json"),
    )
    toc = "".join(f'<li><a href="#{sid}">{title}</a></li>' for sid, title in SECTIONS)
    body = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>beaminfer run: {html.escape(str(manifest.get("scenario_name")))}</title>
<style>{CSS}</style></head><body>
<h1>beaminfer run: {html.escape(str(manifest.get("scenario_name")))}</h1>
<p class="lede">{html.escape(str(manifest.get("scenario_description", "")))}</p>
{top}
<nav id="toc"><h2>Contents</h2><ol>{toc}</ol></nav>
<h2 id="table">Parameters: input vs MAP vs posterior vs Fisher bound</h2>
<p>Layout of the paper's Table 2. MAP errors from the Gauss-Newton Hessian; posterior mean, sd,
94% HDI, rank-normalised R-hat and ESS from ArviZ; the Fisher bound is the marginal
Cramer-Rao bound of the likelihood at the MAP. x*, y* are shown ×10².</p>
{warned}
{_param_table(rows)}
{_kv_table(fitstats, "fit-stats")}
<h2 id="budget">Brightness temperature and its budget</h2>
{budget_html}
<h2 id="window">Beam window function</h2>
{window_html}
<h2 id="beam-model">Beam model and model comparison</h2>
{beam_html}
<h2 id="maps">Transit maps in the x_T–y_T plane</h2>
<p>Data, model at the MAP and residual/σ, around the posterior-mean beam centre.</p>
{maps}
{_img(figs["beam_contours"][0], "beam contours")}
<h2 id="corner">Corner plot</h2>
<p>Posterior of the reported parameters; red lines: the simulation's inputs.</p>
{_img(figs["corner"][0], "corner plot")}
<h2 id="diagnostics">Sampler diagnostics</h2>
{verdict}
{_kv_table(diags, "diagnostics")}
{_img(figs["trace"][0], "trace plots")}
{_img(figs["rank"][0], "rank plots")}
{_img(figs["energy"][0], "energy plot")}
<h2 id="ppc">Posterior predictive check</h2>
<p>For {ppc["n_draws"]} posterior draws θ: χ² of data replicated at θ against χ² of the
observed data at θ; p = P(χ²<sub>rep</sub> ≥ χ²<sub>obs</sub>).</p>
{_kv_table(ppc_pairs, "ppc")}
{_img(figs["ppc"][0], "posterior predictive check")}
<h2 id="provenance">Scenario and provenance</h2>
{_kv_table(prov, "provenance")}
<details><summary>scenario TOML</summary><pre>{html.escape(scen_text)}</pre></details>
<h2 id="files">Files</h2>
{_table(["file", "step", "bytes", "sha256"], _file_rows(manifest), "files")}
</body></html>
"""
    report = d / REPORT
    write_text_atomic(report, body, force=True)
    return [*written, report]


def _file_rows(manifest: dict) -> list[str]:
    return [
        f'<tr><td class="name"><a href="{html.escape(f["path"])}">{html.escape(f["path"])}</a>'
        f'</td><td class="text">{html.escape(f["step"])}</td>{_td(f.get("bytes"))}'
        f'<td class="text"><code title="{f["sha256"]}">{f["sha256"][:16]}…</code></td></tr>'
        for f in manifest.get("files", [])
    ]


__all__ = ["build_report", "parameter_rows", "json_tables", "csv_table"]
