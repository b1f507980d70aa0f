"""Figures of the run report (matplotlib, Agg backend): diagnostics, corner, maps, PPC."""

from __future__ import annotations

import io
import logging
import math
import warnings

import matplotlib.pyplot as plt
import matplotlib.tri
import numpy as np

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.instrument.beams import GaussianBeam

LABELS = {
    "sigma_arcmin": r"$\sigma$ [arcmin]",
    "r": r"$r$",
    "eps_deg": r"$\varepsilon$ [deg]",
    "x_star": r"$x^*_T$",
    "y_star": r"$y^*_T$",
    "r_k_mk": r"$r_k$ [mK]",
}
DB_LEVELS = (-30.0, -20.0, -10.0, -3.0)


def png_bytes(fig, dpi: int = 90) -> bytes:
    """The figure as PNG bytes; closes it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def trace_figure(idata, var_names):
    """ArviZ trace plot (divergences marked as ticks on the x axis)."""
    import arviz as az

    axes = az.plot_trace(idata, var_names=list(var_names), compact=True, divergences="bottom")
    fig = np.asarray(axes).ravel()[0].figure
    fig.set_size_inches(11, 2.0 * len(var_names))
    fig.tight_layout()
    return fig


def rank_figure(idata, var_names):
    """ArviZ rank plots (uniform when the chains mix)."""
    import arviz as az

    n = sum(int(np.prod(idata.posterior[v].shape[2:])) for v in var_names)
    fig, axes = plt.subplots(1, n, figsize=(2.6 * n, 2.6), squeeze=False)
    az.plot_rank(idata, var_names=list(var_names), ax=axes.ravel())
    fig.tight_layout()
    return fig


def energy_figure(idata):
    """ArviZ energy plot: marginal vs transition energy (BFMI in the legend)."""
    import arviz as az

    ax = az.plot_energy(idata, figsize=(6, 3.5))
    return np.asarray(ax).ravel()[0].figure


def corner_figure(samples: np.ndarray, labels, truths):
    """Corner plot (corner package) of the reported parameters; inputs as lines."""
    import corner

    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)  # corner logs "too few points" for short chains
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fig = corner.corner(
                samples,
                labels=labels,
                truths=truths,
                truth_color="#d62728",
                show_titles=True,
                title_fmt=".3g",
                quantiles=(0.16, 0.5, 0.84),
                max_n_ticks=3,
            )
    finally:
        root.setLevel(level)
    return fig


def _offsets_arcmin(x, y, x0, y0):
    return (np.asarray(x) - x0) / RAD_PER_ARCMIN, (np.asarray(y) - y0) / RAD_PER_ARCMIN


def maps_figure(x_t, y_t, data_mk, model_mk, sigma_mk, x0, y0, half_arcmin=None):
    """Data, model and normalised residual of a transit in the x_T-y_T plane."""
    dx, dy = _offsets_arcmin(x_t, y_t, x0, y0)
    res = (np.asarray(data_mk) - np.asarray(model_mk)) / sigma_mk
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), sharex=True, sharey=True)
    vmax = float(np.max(model_mk))
    panels = (
        ("data [mK]", data_mk, "viridis", -0.05 * vmax, vmax),
        ("model at MAP [mK]", model_mk, "viridis", -0.05 * vmax, vmax),
        (r"residual / $\sigma$", res, "RdBu_r", -4.0, 4.0),
    )
    keep = np.ones(dx.size, bool)
    if half_arcmin:
        keep = (np.abs(dx) <= 1.2 * half_arcmin) & (np.abs(dy) <= 1.2 * half_arcmin)
    tri = matplotlib.tri.Triangulation(dx[keep], dy[keep])
    for ax, (title, val, cmap, lo, hi) in zip(axes, panels, strict=True):
        v = np.asarray(val)[keep]
        sc = ax.tripcolor(tri, v, cmap=cmap, vmin=lo, vmax=hi, shading="gouraud")
        fig.colorbar(sc, ax=ax, shrink=0.85)
        ax.set_title(title)
        ax.set_xlabel(r"$x_T - x^*_T$ [arcmin]")
        ax.set_aspect("equal")
        if half_arcmin:
            ax.set_xlim(-half_arcmin, half_arcmin)
            ax.set_ylim(-half_arcmin, half_arcmin)
    axes[0].set_ylabel(r"$y_T - y^*_T$ [arcmin]")
    fig.tight_layout()
    return fig


def beam_contours_figure(true_beam: GaussianBeam | None, fit_beam: GaussianBeam, x0, y0):
    """Beam contours in dB (-3, -10, -20, -30): input (solid) vs recovered (dashed)."""
    ref = true_beam or fit_beam
    half = 4.0 * ref.sigma_arcmin * math.sqrt(max(ref.r, 1.0))
    g = np.linspace(-half, half, 301)
    gx, gy = np.meshgrid(g, g)
    x, y = x0 + gx * RAD_PER_ARCMIN, y0 + gy * RAD_PER_ARCMIN
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.5))
    colors = plt.cm.plasma(np.linspace(0.1, 0.8, len(DB_LEVELS)))
    for beam, ls, label in ((true_beam, "-", "input"), (fit_beam, "--", "posterior mean")):
        if beam is None:
            continue
        db = 10.0 * np.log10(np.maximum(beam.response(x, y), 1e-12))
        ax.contour(gx, gy, db, levels=DB_LEVELS, colors=colors, linestyles=ls, linewidths=1.2)
        ax.plot([], [], "k" + ls, label=label)
    for lev, c in zip(DB_LEVELS, colors, strict=True):
        ax.plot([], [], color=c, label=f"{lev:g} dB")
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x_T - x^*_T$ [arcmin]")
    ax.set_ylabel(r"$y_T - y^*_T$ [arcmin]")
    ax.set_title("beam contours (dB)")
    ax.legend(fontsize=8, loc="upper right")
    if true_beam is not None:
        diff = 100.0 * (fit_beam.response(x, y) - true_beam.response(x, y))
        lim = max(float(np.max(np.abs(diff))), 1e-6)
        im = ax2.pcolormesh(gx, gy, diff, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto")
        fig.colorbar(im, ax=ax2, shrink=0.85, label="% of peak")
        ax2.set_title("recovered - input response")
    else:
        ax2.set_visible(False)
    ax2.set_aspect("equal")
    ax2.set_xlabel(r"$x_T - x^*_T$ [arcmin]")
    fig.tight_layout()
    return fig


def ppc_figure(chi2_rep, chi2_obs, p_value: float):
    """Posterior predictive check: chi2 of replicated data vs chi2 of the data (per draw)."""
    chi2_rep, chi2_obs = np.asarray(chi2_rep), np.asarray(chi2_obs)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    lo = min(chi2_rep.min(), chi2_obs.min())
    hi = max(chi2_rep.max(), chi2_obs.max())
    bins = np.linspace(lo, hi, 31)
    axes[0].hist(chi2_rep, bins=bins, alpha=0.6, label=r"$\chi^2$(replicated)")
    axes[0].hist(chi2_obs, bins=bins, alpha=0.6, label=r"$\chi^2$(observed)")
    axes[0].set_xlabel(r"$\chi^2$")
    axes[0].legend()
    axes[0].set_title(f"posterior predictive p = {p_value:.3f}")
    axes[1].scatter(chi2_obs, chi2_rep, s=8)
    axes[1].plot([lo, hi], [lo, hi], "k--", lw=1)
    axes[1].set_xlabel(r"$\chi^2$(observed, $\theta_s$)")
    axes[1].set_ylabel(r"$\chi^2$(replicated, $\theta_s$)")
    fig.tight_layout()
    return fig
