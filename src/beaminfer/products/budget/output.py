"""The budget as text, CSV, a figure and files."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from beaminfer.formats.files import (
    refuse_existing,
    write_atomic,
    write_json_atomic,
    write_text_atomic,
)
from beaminfer.products.budget.compute import LABELS


# -- output --------------------------------------------------------------------------------------
def format_budget(result: dict) -> str:
    """The budget as a printable text table, one block per target."""
    lines = []
    for t in result["targets"]:
        tb = t["t_b_k"]
        dist = ", ".join(f"{d:.4e}" for d in t["mean_distance_km"])
        lines.append(
            f"{t['target']}  ({t['planet']}, disc {t['disc']}, <d> = {dist} km"
            + (
                f", weights {', '.join(f'{x:.3f}' for x in t['weights'])})"
                if t["combined"]
                else ")"
            )
        )
        lines.append(
            f"  T_b median {tb['median']:.3f} K   68 %: [{tb['ci68'][0]:.3f}, {tb['ci68'][1]:.3f}]"
            f"   95 %: [{tb['ci95'][0]:.3f}, {tb['ci95'][1]:.3f}]   "
            f"sd {tb['sd']:.3f} K ({100 * t['relative_error']:.3f} %)"
        )
        lines.append(f"  {'source':<32}{'share':>9}{'1-sigma %':>11}{'1-sigma K':>11}  input")
        for r in t["rows"]:
            label = ("  " if r["parent"] else "") + r["label"]
            if r["excluded"]:
                lines.append(f"  {label:<32}{'excluded':>9}{'':>22}  {r['input']}")
                continue
            lines.append(
                f"  {label:<32}{100 * r['share']:>8.2f}%{r['sigma_pct']:>10.4f}%"
                f"{r['sigma_k']:>11.4f}  {r['input']}"
            )
        if t.get("consistency"):
            c = t["consistency"]
            lines.append(
                f"  transits agree: chi2 = {c['chi2']:.2f} for {c['dof']} DOF "
                f"(p = {c['p_value']:.3g})"
            )
        for c in t["comparisons"]:
            err = f" +- {c['error_k']:g}" if c["error_k"] else ""
            lines.append(
                f"  vs {c['label']}: {c['t_b_k']:g}{err} K: {c['difference_k']:+.3f} K "
                f"({c['n_sigma']:+.2f} sigma)"
            )
        if t["truth_t_b_k"] is not None:
            lines.append(
                f"  simulation input T_b = {t['truth_t_b_k']:g} K: "
                f"{'inside' if t['truth_in_ci68'] else 'outside'} the 68 % interval, "
                f"{'inside' if t['truth_in_ci95'] else 'outside'} the 95 % interval"
            )
        lines.append("")
    for note in result["notes"]:
        lines.append(f"note: {note}")
    return "\n".join(line.rstrip() for line in lines).rstrip() + "\n"


def _public(obj):
    """A JSON-ready copy: private (``_``) keys dropped, numpy scalars to Python, NaN to None."""
    if isinstance(obj, dict):
        return {k: _public(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, list | tuple):
        return [_public(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


CSV_COLUMNS = (
    "target",
    "planet",
    "source",
    "label",
    "parent",
    "excluded",
    "variance_ln",
    "share_pct",
    "sigma_pct",
    "sigma_k",
    "median_k",
    "ci68_lo_k",
    "ci68_hi_k",
    "ci95_lo_k",
    "ci95_hi_k",
)


def budget_csv(result: dict) -> str:
    """The budget rows as CSV text (the T_b intervals on each target's ``total`` row)."""
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(CSV_COLUMNS)
    for t in result["targets"]:
        tb = t["t_b_k"]
        for r in t["rows"]:
            extra = [tb["median"], *tb["ci68"], *tb["ci95"]] if r["source"] == "total" else [""] * 5
            wr.writerow(
                [
                    t["target"],
                    t["planet"],
                    r["source"],
                    r["label"],
                    r["parent"] or "",
                    int(r["excluded"]),
                    f"{r['variance_ln']:.6e}",
                    f"{100 * r['share']:.4f}",
                    f"{r['sigma_pct']:.6f}",
                    f"{r['sigma_k']:.6f}",
                    *[f"{x:.6f}" if x != "" else "" for x in extra],
                ]
            )
    return buf.getvalue()


def plot_budget(result: dict):
    """Figure: shares of var(ln T_b) per target, and the T_b posteriors with reference lines."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    targets = result["targets"]
    fig = Figure(figsize=(13, 2.8 + 1.3 * len(targets)), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, width_ratios=[1.1, 1])
    bars = ["beam", "correlation", "calibration", "sidelobe", "radii", "distance"]
    height = 0.84 / len(bars)
    for i, t in enumerate(targets):
        by = {r["source"]: r for r in t["rows"]}
        for j, s in enumerate(bars):
            y = i + (j - (len(bars) - 1) / 2) * height
            share = 100 * by[s]["share"]
            ax1.barh(y, share, height=height, color=f"C{j}", label=LABELS[s] if i == 0 else None)
            text = "excluded" if by[s]["excluded"] else f"{share:.3g} %"
            ax1.text(max(share, 0) + 1, y, text, va="center", fontsize=7)
    ax1.axvline(0, color="k", lw=0.8)
    ax1.set_yticks(range(len(targets)), [t["target"] for t in targets])
    ax1.set_ylim(len(targets) - 0.5, -0.5)
    ax1.set_xlim(min(-5, ax1.get_xlim()[0]), 115)
    ax1.set_xlabel("share of var(ln T_b) [%]")
    ax1.set_title("error budget (correlation: the r_k-Omega_main term)")
    ax1.legend(fontsize=8, loc="lower right")

    for i, t in enumerate(targets):
        ax2.hist(
            t["_t_b_draws"],
            bins=120,
            density=True,
            histtype="step",
            color=f"C{i}",
            label=f"{t['target']}: {t['t_b_k']['median']:.2f} K",
        )
        ax2.axvspan(*t["t_b_k"]["ci68"], color=f"C{i}", alpha=0.12)
        for c in t["comparisons"]:
            ax2.axvline(c["t_b_k"], color=f"C{i}", ls=":" if c["preset"] == "paper" else "--")
            if c["error_k"]:
                ax2.axvspan(
                    c["t_b_k"] - c["error_k"], c["t_b_k"] + c["error_k"], color="0.6", alpha=0.3
                )
        if t["truth_t_b_k"] is not None:
            ax2.axvline(t["truth_t_b_k"], color=f"C{i}", lw=2.5, alpha=0.5)
    keys = [Line2D([], [], color="0.3", lw=6, alpha=0.3)]
    names = ["68 % interval"]
    for ls, name in (
        ("-", "simulation input"),
        (":", "paper (assumed)"),
        ("--", "Planck-LFI (Maris et al. 2021)"),
    ):
        keys.append(Line2D([], [], color="0.3", ls=ls))
        names.append(name)
    handles, labels = ax2.get_legend_handles_labels()
    ax2.legend(handles + keys, labels + names, fontsize=8, loc="upper left")
    ax2.set_xlabel("T_b [K]")
    ax2.set_ylabel("posterior density [1/K]")
    ax2.set_title("T_b posterior")
    return fig


OUTPUT_NAMES = ("budget.json", "budget.csv", "budget_shares.png")


def write_budget(result: dict, out_dir, force: bool = False) -> list[Path]:
    """Write budget.json, budget.csv and budget_shares.png atomically; returns the paths.

    Raises
    ------
    OutputExistsError
        One of the outputs exists and ``force`` is False (nothing is written).
    """
    out = Path(out_dir)
    paths = [out / name for name in OUTPUT_NAMES]
    refuse_existing(paths, force)
    fig = plot_budget(result)
    write_json_atomic(paths[0], _public(result), force=True)
    write_text_atomic(paths[1], budget_csv(result), force=True)
    write_atomic(paths[2], lambda p: fig.savefig(p, format="png", dpi=120), force=True)
    return paths
