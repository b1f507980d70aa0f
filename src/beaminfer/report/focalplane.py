"""The focal-plane page of a campaign (``focalplane.html``), from its products only.

Beam ellipses at their focal-plane positions (fitted FWHM contours, magnified), maps of
each parameter's pull z = (mean - truth) / sd, T_b per channel with the budget's shares,
the convergence verdict of every detector and the worst fits.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.constants import ESS_MIN, FWHM_PER_SIGMA, R_HAT_MAX
from beaminfer.formats.files import write_text_atomic
from beaminfer.report.cells import fmt, table
from beaminfer.report.plots import png_bytes

#: How many times the FWHM ellipses are magnified on the focal-plane figure.
ELLIPSE_MAGNIFY = 4.0
#: Worst fits listed.
N_WORST = 10


def _deg(x):
    return np.degrees(np.arcsin(np.clip(np.asarray(x, float), -1, 1)))


def ellipses_figure(results: list[dict]):
    """Fitted FWHM ellipses (magnified) at the beam centres, coloured by channel."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    fig, ax = plt.subplots(figsize=(6.5, 6.0))
    channels = sorted({r["channel"] for r in results})
    colours = dict(zip(channels, plt.cm.tab10.colors, strict=False))
    for rec in results:
        x, y = _deg(rec["x_star_nominal"]), _deg(rec["y_star_nominal"])
        p = rec.get("params", {})
        if rec.get("status") != "ok":
            ax.plot(x, y, "kx")
            continue
        x, y = _deg(p["x_star"]["mean"]), _deg(p["y_star"]["mean"])
        sig = p["sigma_arcmin"]["mean"]
        r = p.get("r", {"mean": 1.0})["mean"]
        eps = p.get("eps_deg", {"mean": 0.0})["mean"]
        fw = FWHM_PER_SIGMA * sig / 60.0 * ELLIPSE_MAGNIFY
        ax.add_patch(
            Ellipse(
                (x, y),
                fw * math.sqrt(r),
                fw / math.sqrt(r),
                angle=eps,
                fill=False,
                color=colours[rec["channel"]],
                lw=1.2 if rec.get("converged") else 2.5,
                ls="-" if rec.get("converged") else "--",
            )
        )
        if len(results) <= 40:
            ax.annotate(rec["name"], (x, y), fontsize=6, ha="center", va="center")
    for ch, c in colours.items():
        ax.plot([], [], color=c, label=ch)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x_T (deg)")
    ax.set_ylabel("y_T (deg)")
    ax.set_title(f"fitted FWHM ellipses x {ELLIPSE_MAGNIFY:g} (dashed: not converged)")
    ax.legend(fontsize=7)
    return fig


def pulls_figure(results: list[dict], names=("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")):
    """Maps of each parameter's pull z at the detectors' positions."""
    import matplotlib.pyplot as plt

    ok = [r for r in results if r.get("status") == "ok"]
    names = [n for n in names if ok and n in ok[0]["params"]]
    fig, axes = plt.subplots(1, max(len(names), 1), figsize=(3.0 * max(len(names), 1), 3.0))
    axes = np.atleast_1d(axes)
    x = _deg([r["x_star_nominal"] for r in ok])
    y = _deg([r["y_star_nominal"] for r in ok])
    for ax, n in zip(axes, names, strict=False):
        z = [r["params"][n]["z"] for r in ok]
        sc = ax.scatter(x, y, c=z, cmap="coolwarm", vmin=-3, vmax=3, s=25)
        ax.set_title(f"{n}: z", fontsize=9)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    if names:  # no detector fitted: an empty figure, no colour scale
        fig.colorbar(sc, ax=axes.tolist(), shrink=0.8)
    return fig


def tb_figure(channels: dict):
    """Combined T_b per channel and planet with its 68/95 % intervals and the input."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.5))
    for i, (_ch, c) in enumerate(sorted(channels.items(), key=lambda kv: kv[1]["frequency_ghz"])):
        for j, (pl, t) in enumerate(sorted(c["planets"].items())):
            f = c["frequency_ghz"] + 0.8 * (j - 0.5)
            tb = t["t_b_k"]
            ax.errorbar(f, tb["median"], yerr=tb["sd"], fmt="o", color=f"C{j}", capsize=3)
            if t["truth_t_b_k"] is not None:
                ax.plot(f, t["truth_t_b_k"], "k_", ms=14)
            if i == 0:
                ax.plot([], [], "o", color=f"C{j}", label=pl)
    ax.plot([], [], "k_", label="input")
    ax.set_xlabel("channel frequency (GHz)")
    ax.set_ylabel("T_b (K)")
    ax.legend(fontsize=7)
    return fig


def _img(fig) -> str:
    return f'<img src="data:image/png;base64,{base64.b64encode(png_bytes(fig)).decode()}">'


def _tr(cells) -> str:
    return "<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"


def _detector_rows(results):
    rows = []
    for r in results:
        rows.append(
            _tr(
                [
                    r["name"],
                    r["channel"],
                    r.get("status", "?"),
                    "yes" if r.get("converged") else "NO",
                    fmt(r.get("max_r_hat", math.nan), 4),
                    f"{r.get('min_ess_bulk', math.nan):.0f}",
                    str(r.get("divergences", "")),
                    fmt(r.get("max_abs_z", math.nan), 2),
                    fmt(r.get("chi2_dof_map", math.nan), 3),
                    html.escape(r.get("error", "")),
                ]
            )
        )
    return rows


def build_page(results: list[dict], channels: dict, out_dir, title: str = "campaign") -> Path:
    """Write ``focalplane.html`` into ``out_dir``; returns its path.

    Parameters
    ----------
    results : list of dict
        Every detector's result.
    channels : dict
        ``channels.json``'s content.
    out_dir : path-like
        The campaign folder.
    title : str
        The page title.
    """
    import matplotlib.pyplot as plt

    n_ok = sum(r.get("status") == "ok" for r in results)
    n_conv = sum(bool(r.get("converged")) for r in results)
    worst = sorted(
        results,
        key=lambda r: -(r.get("max_abs_z", math.inf) if r.get("status") == "ok" else math.inf),
    )[:N_WORST]
    head = [
        "detector",
        "channel",
        "status",
        "converged",
        "max R-hat",
        "min ESS",
        "div",
        "max |z|",
        "chi2/DOF",
        "error",
    ]
    tb_rows = []
    for ch, c in channels["channels"].items():
        for pl, t in c["planets"].items():
            shares = ", ".join(
                f"{row['source']} {100 * row['share']:.0f} %"
                for row in t["rows"]
                if row["parent"] is None and row["source"] not in ("total", "residual")
            )
            tb = t["t_b_k"]
            tb_rows.append(
                _tr(
                    [
                        ch,
                        pl,
                        str(t["n_transits"]),
                        fmt(tb["median"], 5),
                        fmt(tb["sd"], 2),
                        f"{fmt(tb['ci95'][0], 5)} .. {fmt(tb['ci95'][1], 5)}",
                        fmt(t["truth_t_b_k"], 5) if t["truth_t_b_k"] is not None else "",
                        "yes" if t.get("truth_in_ci95") else "NO",
                        shares,
                    ]
                )
            )
    figs = [ellipses_figure(results), pulls_figure(results)]
    if channels["channels"]:
        figs.append(tb_figure(channels["channels"]))
    imgs = [_img(f) for f in figs]
    for f in figs:
        plt.close(f)
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse;font-size:12px}}
td,th{{border:1px solid #ccc;padding:2px 6px}}</style></head><body>
<h1>Focal-plane campaign: {html.escape(title)}</h1>
<p>beaminfer {__version__}. {len(results)} detectors, {n_ok} fitted, {n_conv} converged
(R-hat &le; {R_HAT_MAX:g}, ESS bulk and tail &ge; {ESS_MIN:g}, no divergence).</p>
<h2>Beams on the focal plane</h2>{imgs[0]}
<h2>Pulls z = (posterior mean - input) / posterior sd</h2>{imgs[1]}
<h2>T_b per channel (all transits of all the channel's detectors, one calibration error
per channel)</h2>{imgs[2] if len(imgs) > 2 else ""}
{
        table(
            [
                "channel",
                "planet",
                "transits",
                "T_b median (K)",
                "sd (K)",
                "95 %",
                "input (K)",
                "input in 95 %",
                "budget shares",
            ],
            tb_rows,
        )
    }
<h2>Worst fits (largest |z|)</h2>{table(head, _detector_rows(worst))}
<h2>Every detector</h2>{table(head, _detector_rows(results))}
</body></html>
"""
    return write_text_atomic(Path(out_dir) / "focalplane.html", body)
