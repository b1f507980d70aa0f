"""Ensemble results: a netCDF file, rank-histogram and ECDF-difference figures, a Markdown page."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import stats

from beaminfer.formats.files import atomic_path, write_text_atomic
from beaminfer.formats.provenance import version_attrs
from beaminfer.products.calibration import ranks as rk
from beaminfer.products.calibration.analysis import analyse
from beaminfer.products.calibration.config import INTERVALS, EnsembleConfig, param_names


def to_dataset(cfg: EnsembleConfig, results: list[dict], summary: dict):
    """xarray Dataset: per-simulation ranks, truths, posterior moments, diagnostics; tests."""
    import xarray as xr

    names = list(param_names(cfg.model))
    n = len(results)

    def grid(key, fill=np.nan, dtype=float):
        a = np.full((n, len(names)), fill, dtype=dtype)
        for i, r in enumerate(results):
            if r["status"] == "ok":
                for j, p in enumerate(names):
                    a[i, j] = r["params"][p][key]
        return a

    inside = np.zeros((n, len(names), len(INTERVALS)), dtype=np.int8)
    for i, r in enumerate(results):
        if r["status"] == "ok":
            for j, p in enumerate(names):
                for k, lev in enumerate(INTERVALS):
                    inside[i, j, k] = r["params"][p]["inside"][f"{lev:.2f}"]
    sim = np.array([r["index"] for r in results])
    ds = xr.Dataset(
        {
            "rank": (("sim", "param"), grid("rank", -1, int), {"long_name": "rank 0..L"}),
            "truth": (("sim", "param"), grid("truth")),
            "posterior_mean": (("sim", "param"), grid("mean")),
            "posterior_sd": (("sim", "param"), grid("sd")),
            "r_hat": (("sim", "param"), grid("r_hat")),
            "ess_bulk": (("sim", "param"), grid("ess_bulk")),
            "ess_tail": (("sim", "param"), grid("ess_tail")),
            "inside": (("sim", "param", "interval"), inside),
            "converged": ("sim", np.array([int(r["converged"]) for r in results], np.int8)),
            "failed": ("sim", np.array([int(r["status"] != "ok") for r in results], np.int8)),
            "divergences": ("sim", np.array([r.get("divergences", -1) for r in results])),
            "wall_s": ("sim", np.array([r["wall_s"] for r in results])),
            "chi2": ("param", [summary["params"][p]["chi2"]["chi2"] for p in names]),
            "chi2_dof": ("param", [summary["params"][p]["chi2"]["dof"] for p in names]),
            "chi2_p_value": ("param", [summary["params"][p]["chi2"]["p_value"] for p in names]),
            "outside_ecdf_band": (
                "param",
                np.array([int(summary["params"][p]["outside_ecdf_band"]) for p in names], np.int8),
            ),
            "coverage": (
                ("param", "interval"),
                [
                    [
                        summary["params"][p]["coverage"][f"{lev:.2f}"]["coverage"]
                        for lev in INTERVALS
                    ]
                    for p in names
                ],
            ),
            "coverage_error": (
                ("param", "interval"),
                [
                    [summary["params"][p]["coverage"][f"{lev:.2f}"]["error"] for lev in INTERVALS]
                    for p in names
                ],
            ),
        },
        coords={"sim": sim, "param": names, "interval": list(INTERVALS)},
    )

    ds.attrs.update(
        {
            "title": f"beaminfer validate: {cfg.mode} ensemble",
            **version_attrs(),
            "config_json": json.dumps({k: v for k, v in cfg.to_dict().items()}),
            "config_digest": cfg.digest(),
            "n_ranks": cfg.n_ranks,
            "pooled_chi2": summary["pooled_chi2"]["chi2"],
            "pooled_chi2_p_value": summary["pooled_chi2"]["p_value"],
            "pooled_tail_chi2_p_value": summary["pooled_tail_chi2"]["p_value"],
            "pooled_coverage_95": summary["pooled_coverage_95"]["coverage"],
            "n_unconverged": summary["n_unconverged"],
            "n_failed": summary["n_failed"],
        }
    )
    return ds


def plot(cfg: EnsembleConfig, results: list[dict], path) -> Path:
    """Rank histograms (top) and ECDF differences with 95 % simultaneous bands (bottom)."""
    import matplotlib.pyplot as plt

    names = list(param_names(cfg.model))
    ok = [r for r in results if r["status"] == "ok"]
    fig, axes = plt.subplots(2, len(names), figsize=(2.6 * len(names), 5.2), squeeze=False)
    for j, p in enumerate(names):
        r = np.array([s["params"][p]["rank"] for s in ok], dtype=int)
        n_bins = int(np.clip(r.size // 5, 2, 20))
        edges = np.round(np.linspace(0, cfg.n_ranks + 1, n_bins + 1))
        ax = axes[0, j]
        ax.hist(r, bins=edges, color="0.6", edgecolor="k")
        expect = r.size * np.diff(edges) / (cfg.n_ranks + 1)
        ax.stairs(expect, edges, color="C3")
        lo = stats.binom.ppf(0.005, r.size, np.diff(edges) / (cfg.n_ranks + 1))
        hi = stats.binom.ppf(0.995, r.size, np.diff(edges) / (cfg.n_ranks + 1))
        ax.stairs(hi, edges, baseline=lo, fill=True, color="C3", alpha=0.2)
        ax.set_title(p, fontsize=9)
        ax.set_xlabel("rank")
        ax = axes[1, j]
        z, d = rk.ecdf_difference(r, cfg.n_ranks)
        if z.size:
            zb, blo, bhi, _ = rk.simultaneous_band(r.size, z.size)
            ax.fill_between(zb, blo, bhi, step="post", color="C0", alpha=0.2)
            ax.step(z, d, where="post", color="k")
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_xlabel("fractional rank")
    axes[0, 0].set_ylabel("simulations")
    axes[1, 0].set_ylabel("ECDF - uniform")
    fig.suptitle(f"{cfg.mode.upper()}: {len(ok)} simulations, L = {cfg.n_ranks}", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


def markdown(cfg: EnsembleConfig, summary: dict, figure: str) -> str:
    """The ensemble's Markdown page: settings, pooled tests, one row per parameter, verdicts."""
    lines = [
        f"# beaminfer validate: {cfg.mode}",
        "",
        f"- simulations: {summary['n_sims']} ({summary['n_failed']} failed, "
        f"{summary['n_unconverged']} not converged: R-hat <= {cfg.r_hat_max}, "
        f"ESS >= {cfg.ess_min}, no divergence; all that ran are included)",
        f"- model: {cfg.model}; chains {cfg.chains} x {cfg.draws} draws, warmup {cfg.warmup}; "
        f"L = {cfg.n_ranks}; likelihood noise scale {cfg.noise_scale_in_likelihood}",
        f"- mean wall time per simulation (one worker): {summary['mean_wall_s_per_sim']:.1f} s",
        f"- pooled chi2 = {summary['pooled_chi2']['chi2']:.1f} / {summary['pooled_chi2']['dof']} "
        f"dof, p = {summary['pooled_chi2']['p_value']:.3g}",
        f"- pooled extreme-rank chi2 (lowest/highest 5 % of ranks vs the rest) = "
        f"{summary['pooled_tail_chi2']['chi2']:.1f} / {summary['pooled_tail_chi2']['dof']} dof, "
        f"p = {summary['pooled_tail_chi2']['p_value']:.3g}",
        f"- pooled 95 % coverage = {summary['pooled_coverage_95']['coverage']:.3f} +- "
        f"{summary['pooled_coverage_95']['error']:.3f} (binomial p = "
        f"{summary['pooled_coverage_95']['p_value']:.3g})",
        "",
        "| parameter | chi2 / dof | p | ECDF in band | cov 50 % | cov 68 % | cov 95 % | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p, s in summary["params"].items():
        c = s["coverage"]
        cells = [f"{c[k]['coverage']:.2f} +- {c[k]['error']:.2f}" for k in ("0.50", "0.68", "0.95")]
        lines.append(
            f"| {p} | {s['chi2']['chi2']:.1f} / {s['chi2']['dof']} | {s['chi2']['p_value']:.3g} "
            f"| {'no' if s['outside_ecdf_band'] else 'yes'} | {' | '.join(cells)} "
            f"| {s['verdict']} |"
        )
    lines += ["", f"![rank histograms and ECDF differences]({figure})", ""]
    return "\n".join(lines)


def write_report(cfg: EnsembleConfig, results: list[dict], out_dir) -> dict:
    """Write validation.nc, validation.png and validation.md to ``out_dir``; returns the summary."""
    out_dir = Path(out_dir)
    summary = analyse(cfg, results)
    ds = to_dataset(cfg, results, summary)
    with atomic_path(out_dir / "validation.nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    plot(cfg, results, out_dir / "validation.png")
    write_text_atomic(out_dir / "validation.md", markdown(cfg, summary, "validation.png"))
    return summary


#: the files :func:`write_report` writes in the ensemble's folder
REPORT_FILES = ("validation.nc", "validation.png", "validation.md")


def summary_text(summary: dict, out_dir) -> str:
    """A few lines for the terminal: each parameter's tests and verdict, the counts, the files.

    Parameters
    ----------
    summary : dict
        :func:`analyse`'s summary.
    out_dir : path-like
        The ensemble's folder.

    Returns
    -------
    str
        The text, without a final newline.
    """
    lines = [
        f"{name:<10} chi2 p = {s['chi2']['p_value']:.3g}  "
        f"cov95 = {s['coverage']['0.95']['coverage']:.2f}  {s['verdict']}"
        for name, s in summary["params"].items()
    ]
    lines.append(
        f"{summary['n_sims']} simulations ({summary['n_unconverged']} not converged, "
        f"{summary['n_failed']} failed)"
    )
    lines += [str(Path(out_dir) / f) for f in REPORT_FILES]
    return "\n".join(lines)
