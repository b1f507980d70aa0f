"""The products of ``beaminfer shape``: FITS maps, contour plots and the JSON summary.

Every file is written atomically through `beaminfer.formats.files`; nothing is written
until the whole computation succeeded, and existing outputs are refused (unless
``force``) before it starts.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.formats.files import atomic_path, refuse_existing, write_json_atomic
from beaminfer.products.shape.compute import (
    CONTOUR_DB,
    PLOT_HALF_WIDTH_ARCMIN,
    BeamMap,
    ShapeResult,
    shape_from_tods,
)

__all__ = [
    "OUTPUT_NAMES",
    "COMPARE_OUTPUT_NAMES",
    "output_names",
    "format_shape",
    "write_shape",
    "make_shape",
]

#: Files written by every run.
OUTPUT_NAMES = ("shape_map.fits", "shape_map.png", "shape_summary.json")
#: Files added by ``--compare-fit``.
COMPARE_OUTPUT_NAMES = ("shape_compare_fit.png", "shape_compare_fit.fits")


def output_names(compare: bool) -> tuple[str, ...]:
    """The names of the files a run writes.

    Parameters
    ----------
    compare : bool
        Whether the run compares with a fit file.

    Returns
    -------
    tuple of str
        The file names, in the order they are reported.
    """
    return OUTPUT_NAMES + (COMPARE_OUTPUT_NAMES if compare else ())


# ---------------------------------------------------------------------------- FITS
def _fits_header(bmap: BeamMap, fits):
    h = fits.Header()
    n = bmap.u_arcmin.size
    for ax, name in ((1, "U"), (2, "V")):
        h[f"CTYPE{ax}"] = (f"{name}-OFFSET", f"{'x_T' if ax == 1 else 'y_T'} - centre")
        h[f"CUNIT{ax}"] = ("arcmin", "direction-cosine offset x 10800/pi")
        h[f"CRPIX{ax}"] = ((n + 1) / 2.0, "centre pixel (1-based)")
        h[f"CRVAL{ax}"] = (0.0, "offset at CRPIX")
        h[f"CDELT{ax}"] = (bmap.pixel_arcmin, "pixel size (arcmin)")
    h["X_CENTRE"] = (bmap.x0, "beam centre x_T (direction cosine)")
    h["Y_CENTRE"] = (bmap.y0, "beam centre y_T (direction cosine)")
    return h


def _hdu_list(bmap: BeamMap, extra: dict):
    from astropy.io import fits

    head = _fits_header(bmap, fits)
    prim = fits.PrimaryHDU(bmap.value.astype(np.float64), header=head)
    prim.header["BUNIT"] = ("peak", "beam response, units of the peak")
    prim.header["EXTNAME"] = "BEAM"
    prim.header["ORIGIN"] = f"beaminfer {__version__}"
    hdus = [prim]
    for name, (arr, unit) in extra.items():
        h = fits.ImageHDU(np.asarray(arr), header=head.copy(), name=name)
        h.header["BUNIT"] = unit
        hdus.append(h)
    return fits.HDUList(hdus)


def _fine_hdus(fine, bmap: BeamMap, j_true, j_fit):
    """TRUE, FIT_FINE and TRUE_MINUS_FIT on the fine comparison grid."""
    from astropy.io import fits

    out = []
    for name, arr in (("TRUE", j_true), ("FIT_FINE", j_fit), ("TRUE_MINUS_FIT", j_true - j_fit)):
        h = fits.ImageHDU(np.asarray(arr, np.float64), name=name)
        for ax, lab in ((1, "U"), (2, "V")):
            h.header[f"CTYPE{ax}"] = f"{lab}-OFFSET"
            h.header[f"CUNIT{ax}"] = "arcmin"
            h.header[f"CRPIX{ax}"] = (fine.size + 1) / 2.0
            h.header[f"CRVAL{ax}"] = 0.0
            h.header[f"CDELT{ax}"] = float(fine[1] - fine[0])
        h.header["X_CENTRE"] = bmap.x0
        h.header["Y_CENTRE"] = bmap.y0
        h.header["BUNIT"] = "peak"
        out.append(h)
    return out


def _map_hdus(result: ShapeResult):
    bmap = result.bmap
    hdul = _hdu_list(
        bmap,
        {
            "NOISE": (bmap.noise, "peak"),
            "BEAM_DB": (bmap.value_db, "dB"),
            "HITS": (bmap.hits.astype(np.int32), "samples"),
        },
    )
    hdul[0].header["SNR1_DB"] = (result.snr1_db, "beam level where S/N = 1 (dB)")
    return hdul


def _compare_hdus(result: ShapeResult):
    bmap, cmp = result.bmap, result.comparison
    extra = {"FIT": (cmp.j_fit, "peak"), "DATA_MINUS_FIT": (bmap.value - cmp.j_fit, "peak")}
    hdul = _hdu_list(bmap, extra)
    if cmp.j_true is not None:
        hdul.extend(_fine_hdus(cmp.fine_arcmin, bmap, cmp.j_true, cmp.j_fine))
    return hdul


# ---------------------------------------------------------------------------- plots
def _filled_db(bmap: BeamMap) -> np.ndarray:
    """dB map for display: empty pixels get the weighted mean of their 3x3 neighbours.

    Pixels finer than the sample spacing leave empty rows; contours need them filled.
    The FITS map keeps NaN there.
    """
    from scipy.ndimage import convolve

    w = np.where(bmap.hits > 0, np.nan_to_num(bmap.noise, nan=np.inf) ** -2.0, 0.0)
    wb = w * np.nan_to_num(bmap.value)
    k = np.ones((3, 3))
    sw, swb = convolve(w, k, mode="constant"), convolve(wb, k, mode="constant")
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.where(bmap.hits > 0, bmap.value, np.where(sw > 0, swb / sw, np.nan))
        return np.where(val > 0, 10.0 * np.log10(val), np.nan)


def _contour_panel(ax, u, v, db, title, levels=CONTOUR_DB, **kw):
    lv = sorted(levels)
    kw.setdefault("linestyles", "solid")
    masked = np.ma.masked_invalid(np.clip(db, min(lv) - 5.0, 0.0))
    cs = ax.contour(u, v, masked, levels=lv, **kw)
    ax.clabel(cs, fmt="%g", fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x_T - x0 (arcmin)")
    ax.set_ylabel("y_T - y0 (arcmin)")
    ax.set_title(title, fontsize=9)
    return cs


def _limit(axes) -> None:
    for ax in axes:
        ax.set_xlim(-PLOT_HALF_WIDTH_ARCMIN, PLOT_HALF_WIDTH_ARCMIN)
        ax.set_ylim(-PLOT_HALF_WIDTH_ARCMIN, PLOT_HALF_WIDTH_ARCMIN)


def _shown_levels(result: ShapeResult) -> list[float]:
    """The contour levels drawn for the recovered map: those with S/N > 3."""
    shown = [lv for lv in CONTOUR_DB if lv > result.snr3_db]
    return shown or list(CONTOUR_DB[:1])


def _map_figure(result: ShapeResult, db_plot):
    import matplotlib.pyplot as plt

    bmap = result.bmap
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    _contour_panel(
        axes[0],
        bmap.u_arcmin,
        bmap.v_arcmin,
        db_plot,
        f"recovered beam (dB), {len(result.samples)} TOD(s); S/N = 1 at {result.snr1_db:.1f} dB",
        levels=_shown_levels(result),
        colors="k",
        linewidths=0.8,
    )
    im = axes[1].imshow(
        10 * np.log10(bmap.noise),
        origin="lower",
        extent=(
            bmap.u_arcmin[0] - bmap.pixel_arcmin / 2,
            bmap.u_arcmin[-1] + bmap.pixel_arcmin / 2,
            bmap.v_arcmin[0] - bmap.pixel_arcmin / 2,
            bmap.v_arcmin[-1] + bmap.pixel_arcmin / 2,
        ),
        cmap="viridis",
    )
    fig.colorbar(im, ax=axes[1], label="noise per pixel (dB of peak)")
    axes[1].set_title(f"noise; pixel {bmap.pixel_arcmin:g}'", fontsize=9)
    axes[1].set_xlabel("x_T - x0 (arcmin)")
    _limit(axes)
    fig.tight_layout()
    return fig


def _compare_figure(result: ShapeResult, db_plot):
    import matplotlib.pyplot as plt

    bmap, cmp = result.bmap, result.comparison
    shown = _shown_levels(result)
    has_true = cmp.j_true is not None
    ncols = 3 if has_true else 1
    fig, axes = plt.subplots(1, ncols, figsize=(5.5 * ncols, 5), squeeze=False)
    axes = axes[0]
    fit_db = 10 * np.log10(np.maximum(cmp.j_fit, 1e-30))
    u, v = bmap.u_arcmin, bmap.v_arcmin
    title = "recovered (black) vs fit (red), dB"
    _contour_panel(axes[0], u, v, db_plot, title, levels=shown, colors="k", linewidths=0.8)
    _contour_panel(
        axes[0], u, v, fit_db, title, levels=shown, colors="r", linewidths=0.8, linestyles="--"
    )
    if has_true:
        fine = cmp.fine_arcmin
        true_db = 10 * np.log10(np.maximum(cmp.j_true, 1e-30))
        fine_db = 10 * np.log10(np.maximum(cmp.j_fine, 1e-30))
        title = "true beam (black) vs fit (red), dB"
        _contour_panel(axes[1], fine, fine, true_db, title, colors="k", linewidths=0.8)
        _contour_panel(
            axes[1], fine, fine, fine_db, title, colors="r", linewidths=0.8, linestyles="dashed"
        )
        resid = cmp.j_true - cmp.j_fine
        lim = float(np.max(np.abs(resid)))
        im = axes[2].imshow(
            resid,
            origin="lower",
            cmap="RdBu_r",
            vmin=-lim,
            vmax=lim,
            extent=(fine[0] - 0.5, fine[-1] + 0.5, fine[0] - 0.5, fine[-1] + 0.5),
        )
        fig.colorbar(im, ax=axes[2], label="true - fit (units of the peak)")
        axes[2].set_title("residual true beam - fitted Gaussian", fontsize=9)
    _limit(axes)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------- writing
def _write_fits(path: Path, hdul) -> None:
    with atomic_path(path) as tmp:
        hdul.writeto(tmp, overwrite=True)


def _write_png(path: Path, fig) -> None:
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
    finally:
        plt.close(fig)


def format_shape(result: ShapeResult) -> str:
    """The one-line report of a run: the S/N = 1 and 1-dB accuracy levels.

    Parameters
    ----------
    result : ShapeResult
        The run.

    Returns
    -------
    str
        The line, with its newline.
    """
    return (
        f"S/N = 1 at {result.snr1_db:.2f} dB; "
        f"1-dB accuracy down to {result.accuracy_1db_db:.2f} dB\n"
    )


def write_shape(result: ShapeResult, out_dir, force: bool = False) -> list[Path]:
    """Write the products of a run into ``out_dir``.

    Parameters
    ----------
    result : ShapeResult
        The run (`shape_from_tods`).
    out_dir : path-like
        The output folder (created if missing).
    force : bool
        Overwrite existing files (else `OutputExistsError` before anything is written).

    Returns
    -------
    list of Path
        The files written, in the order of `output_names`.
    """
    out = Path(out_dir)
    paths = [out / n for n in output_names(result.comparison is not None)]
    refuse_existing(paths, force)
    db_plot = _filled_db(result.bmap)
    _write_fits(out / "shape_map.fits", _map_hdus(result))
    _write_png(out / "shape_map.png", _map_figure(result, db_plot))
    if result.comparison is not None:
        _write_fits(out / "shape_compare_fit.fits", _compare_hdus(result))
        _write_png(out / "shape_compare_fit.png", _compare_figure(result, db_plot))
    write_json_atomic(out / "shape_summary.json", result.summary)
    return paths


def make_shape(tods, out_dir, *, force: bool = False, **options) -> tuple[ShapeResult, list[Path]]:
    """The whole ``beaminfer shape``: refuse existing outputs, compute, write.

    Parameters
    ----------
    tods : sequence of path-like
        TOD files.
    out_dir : path-like
        Output folder.
    force : bool
        Overwrite existing outputs.
    **options
        Passed to `shape_from_tods` (``pixel_arcmin``, ``half_width_arcmin``,
        ``same_optics``, ``fit``, ``compare_fit``).

    Returns
    -------
    result : ShapeResult
        The computation.
    paths : list of Path
        The files written.
    """
    out = Path(out_dir)
    refuse_existing([out / n for n in output_names(bool(options.get("compare_fit")))], force)
    result = shape_from_tods(tods, **options)
    return result, write_shape(result, out, force=True)
