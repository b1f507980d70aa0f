"""The report's beam-model section: model and order, the PSIS-LOO table, the recovered beam.

Reads the run's ``beam_model.json`` (the chosen model's posterior-mean beam against
the input beam) and, for ``--model auto``, ``compare.json`` (the LOO table with its
Pareto-k diagnostics and the order sequence).
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from beaminfer.products.compare.agreement import describe
from beaminfer.report.cells import fmt, kv_table, table, td
from beaminfer.report.results import img, read_optional

#: The LOO table's columns (compare.json's keys) and headings.
LOO_COLUMNS = (
    ("rank", "rank"),
    ("elpd_loo", "elpd_loo"),
    ("se", "se"),
    ("elpd_diff", "d_loo"),
    ("dse", "dse"),
    ("weight", "weight"),
    ("p_loo", "p_loo"),
    ("max_pareto_k", "max Pareto k"),
    ("n_pareto_k_bad", "rings k &gt; 0.7"),
    ("n_params", "beam parameters"),
    ("warning", "ArviZ warning"),
)


def difference_figure(rec: dict) -> bytes:
    """PNG: |recovered - input| in dB of the peak, with the input's contours.

    Parameters
    ----------
    rec : dict
        beam_model.json (``u_arcmin``, ``v_arcmin``, ``difference``, ``input_db``).

    Returns
    -------
    bytes
        The figure.
    """
    import matplotlib.pyplot as plt

    from beaminfer.report.plots import png_bytes

    u, v = np.asarray(rec["u_arcmin"]), np.asarray(rec["v_arcmin"])
    diff = np.asarray(rec["difference"], float)
    db = 10.0 * np.log10(np.maximum(np.abs(diff), 1e-6))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    im = axes[0].pcolormesh(u, v, db.T, vmin=-50, vmax=-10, cmap="magma", shading="auto")
    fig.colorbar(im, ax=axes[0], label="|recovered − input| (dB of peak)")
    cs = axes[0].contour(u, v, np.asarray(rec["input_db"]).T, [-20, -10, -3], colors="c")
    axes[0].clabel(cs, fmt="%d dB")
    axes[0].set_title("|recovered − input|, dB; input contours")
    lim = float(np.max(np.abs(diff))) or 1.0
    im = axes[1].pcolormesh(u, v, diff.T, vmin=-lim, vmax=lim, cmap="RdBu_r", shading="auto")
    fig.colorbar(im, ax=axes[1], label="recovered − input (fraction of peak)")
    axes[1].contour(u, v, np.asarray(rec["input_db"]).T, [-20], colors="k")
    axes[1].set_title("signed difference; −20 dB contour")
    for ax in axes:
        ax.set_xlabel("u (arcmin)")
        ax.set_ylabel("v (arcmin)")
        ax.set_aspect("equal")
    return png_bytes(fig)


def _loo_rows(compare: dict, selected: str) -> list[str]:
    rows = []
    for m in compare.get("models", []):
        cls = ' class="good"' if m["name"] == selected else ""
        cells = "".join(td(m.get(k), digits=5) for k, _ in LOO_COLUMNS)
        rows.append(f'<tr{cls}><td class="name">{html.escape(m["name"])}</td>{cells}</tr>')
    return rows


def agreement_pairs(agreement: dict) -> list[tuple[str, str]]:
    """Rows of the derived-product check behind the choice (compare.json's ``agreement``).

    Parameters
    ----------
    agreement : dict
        :func:`beaminfer.products.compare.compute.choose`'s record (empty: no rows).

    Returns
    -------
    list of (str, str)
        The reference model, then one row per simpler model checked against it.
    """
    ref = agreement.get("reference")
    if not ref:
        return []

    rows = [("reference (richest model within 2 dse)", ref)]
    for name, rec in agreement.get("models", {}).items():
        rows.append((f"{name} vs {ref}", describe(rec)))
    return rows


def beam_model_section(d: Path, selected_stem: str = "") -> tuple[str, dict]:
    """The section's HTML and its figures (name -> PNG bytes).

    Parameters
    ----------
    d : Path
        The run directory.
    selected_stem : str
        The chosen model's product stem (its name in the LOO table).

    Returns
    -------
    tuple
        (HTML, {"beam_difference": png}); a notice and no figure when the run has no
        beam_model.json.
    """
    rec = read_optional(d / "beam_model.json")
    if rec is None:
        return '<p class="bad">no beam_model.json in this run.</p>', {}
    compare = read_optional(d / "compare.json")
    seq = (compare or {}).get("sequence", {})
    order = int(rec.get("order", 0))
    pairs = [
        ("beam model", rec.get("model")),
        ("Gauss-Hermite order", order if order else "0 (the elliptical Gaussian of Eq. 1)"),
        ("chosen by", "PSIS-LOO (--model auto)" if seq else "the run's --model"),
    ]
    if seq:
        pairs += [
            ("candidates fitted", ", ".join(seq.get("fitted", []))),
            ("sequence stopped", seq.get("stop")),
            ("rule", compare.get("rule")),
        ]
        pairs += agreement_pairs(compare.get("agreement") or {})
    pairs += [
        ("Ω_main on the sphere, per unit peak (sr)", rec.get("omega_sphere_sr")),
        ("Ω_main in the plane, per unit peak (sr)", rec.get("omega_plane_sr")),
    ]
    inp = rec.get("input")
    if inp:
        pairs += [
            ("input beam Ω_main on the sphere (sr)", inp.get("omega_sphere_sr")),
            ("recovered / input Ω_sphere − 1", rec.get("omega_sphere_rel_diff")),
            (
                f"max |recovered − input| inside the input's {fmt(rec.get('match_level_db'))} dB "
                "contour (fraction of peak)",
                rec.get("max_abs_difference_in_contour"),
            ),
        ]
    parts = [
        "<p>The beam model the posterior was drawn with, and (for <code>--model auto</code>) "
        "the PSIS-LOO comparison, leave one ring out, of every candidate: the chosen row is "
        "highlighted; Pareto k &gt; 0.7 marks rings whose leave-one-out estimate is "
        'unreliable. The residual map of the chosen model is in <a href="#maps">the transit '
        "maps</a>.</p>",
        kv_table(pairs, "beam-model-table"),
    ]
    if compare:
        parts.append(
            table(
                ["model", *(h for _, h in LOO_COLUMNS)],
                _loo_rows(compare, selected_stem),
                "loo",
            )
        )
    figs = {}
    if inp and "difference" in rec:
        figs["beam_difference"] = difference_figure(rec)
        parts.append(
            "<p>Recovered (posterior-mean beam, peak 1) minus input beam on a "
            f"{len(rec['u_arcmin'])} × {len(rec['v_arcmin'])} grid around the fitted centre.</p>"
        )
        parts.append(img(figs["beam_difference"], "recovered minus input beam"))
    return "\n".join(parts), figs
