"""``beaminfer shape``: the main-beam map recovered directly from transit samples."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

CONTOUR_DB = (-3.0, -6.0, -10.0, -15.0, -20.0, -25.0, -30.0, -35.0)
OUTPUTS = ("shape_map.fits", "shape_map.png", "shape_summary.json")
PLOT_HALF_WIDTH_ARCMIN = 100.0
TRUE_STEP_ARCMIN = 1.0  # grid of the true-vs-fit comparison
COMPARE_OUTPUTS = ("shape_compare_fit.png", "shape_compare_fit.fits")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "shape",
        help="recover the beam map directly from the samples of transit TODs",
        description="Invert Eq. 1: each sample's total_mk / (r_k (<d>/d)^2), r_k and the "
        "beam centre from the TOD's own peak (or --fit), binned on a regular x_T-y_T grid "
        "of offsets from the beam centre (inverse-variance mean per pixel; several TODs "
        "averaged). Writes shape_map.fits (map, noise, dB map, hits), shape_map.png (dB "
        "contours as the paper's Figs. 4-5) and shape_summary.json (S/N = 1 level, inputs "
        "with sha256). See docs/shape.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("tods", nargs="*", help="TOD netCDF file(s): transits, radiometers, beams")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--same-optics",
        action="store_true",
        help="the TODs are of different beams with the same optics: align each on its own "
        "centre (without it all TODs must share the nominal beam centre)",
    )
    p.add_argument("--pixel-arcmin", type=float, default=5.0, help="map pixel size")
    p.add_argument(
        "--half-width-arcmin",
        type=float,
        default=None,
        help="map half width (default: all samples)",
    )
    p.add_argument(
        "--fit",
        default=None,
        help="take r_k and the beam centre of each TOD from this `beaminfer fit` JSON "
        "instead of the TOD's own peak",
    )
    p.add_argument(
        "--compare-fit",
        default=None,
        help="a `beaminfer fit` JSON: overlay its Gaussian and, for a grid-beam TOD, write "
        "the residual true beam - fitted Gaussian (paper Figs. 6-7)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


# ---------------------------------------------------------------------------- helpers
def _fits_header(bmap, fits):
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


def _hdu_list(bmap, extra: dict, version: str):
    from astropy.io import fits

    head = _fits_header(bmap, fits)
    prim = fits.PrimaryHDU(bmap.value.astype(np.float64), header=head)
    prim.header["BUNIT"] = ("peak", "beam response, units of the peak")
    prim.header["EXTNAME"] = "BEAM"
    prim.header["ORIGIN"] = f"beaminfer {version}"
    hdus = [prim]
    for name, (arr, unit) in extra.items():
        h = fits.ImageHDU(np.asarray(arr), header=head.copy(), name=name)
        h.header["BUNIT"] = unit
        hdus.append(h)
    return fits.HDUList(hdus)


def _write_fits(path, hdul, force):
    from beaminfer.formats.files import atomic_path

    with atomic_path(path, force=force) as tmp:
        hdul.writeto(tmp, overwrite=True)


def _savefig(fig, path, force):
    from beaminfer.formats.files import atomic_path

    with atomic_path(path, force=force) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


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


def _fine_hdus(fine, bmap, j_true, j_fit):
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


def _filled_db(bmap) -> np.ndarray:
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


def _true_grid_beam(attrs):
    """The TOD's true grid beam, from the scenario it carries and the recorded grid source."""
    import dataclasses

    from beaminfer.config.scenario import loads
    from beaminfer.errors import BeamInferError
    from beaminfer.formats.files import sha256_file
    from beaminfer.instrument.realistic import load_grid_beam

    src = str(attrs.get("grid_source", ""))
    if not src or not Path(src).is_file():
        raise BeamInferError(f"--compare-fit: the TOD's beam file {src!r} is not available")
    want = str(attrs.get("grid_sha256", ""))
    if want and sha256_file(src) != want:
        raise BeamInferError(f"--compare-fit: {src} changed since the simulation (sha256)")
    sc = loads(str(attrs["scenario_toml"]), "<TOD scenario>")
    sc = dataclasses.replace(sc, beam=dataclasses.replace(sc.beam, grid_file=src))
    return load_grid_beam(sc)


# ---------------------------------------------------------------------------- run
def run(args) -> int:
    from beaminfer import __version__
    from beaminfer.errors import BeamInferError
    from beaminfer.formats.files import refuse_existing, sha256_file, write_json_atomic
    from beaminfer.science.shape import (
        ACCURACY_1DB_SNR,
        bin_map,
        gaussian_beam_model,
        normalise_tod,
        read_fit,
        snr_level_db,
    )

    if not args.tods:
        raise BeamInferError("shape: no TOD file given")
    out = Path(args.out)
    names = OUTPUTS + (COMPARE_OUTPUTS if args.compare_fit else ())
    refuse_existing([out / n for n in names], args.force)
    if not (args.pixel_arcmin > 0 and math.isfinite(args.pixel_arcmin)):
        raise BeamInferError(f"--pixel-arcmin must be > 0, got {args.pixel_arcmin}")
    fit = read_fit(args.fit) if args.fit else None
    cmp_fit = read_fit(args.compare_fit) if args.compare_fit else None
    samples = [normalise_tod(p, fit) for p in args.tods]
    if not args.same_optics:
        a0 = samples[0].attrs
        for s in samples[1:]:
            same = all(
                abs(float(s.attrs[k]) - float(a0[k])) < 1e-9
                for k in ("x_star_nominal", "y_star_nominal")
            )
            if not same:
                raise BeamInferError(
                    f"{s.path}: another beam (x_star_nominal, y_star_nominal differ from "
                    f"{samples[0].path}); use --same-optics to align each beam on its centre"
                )
        samples = [
            type(s)(
                s.path,
                s.u_rad + (s.x0 - samples[0].x0),
                s.v_rad + (s.y0 - samples[0].y0),
                s.b,
                s.sigma_b,
                samples[0].x0,
                samples[0].y0,
                s.r_k_mk,
                s.source,
                s.attrs,
            )
            for s in samples
        ]
    bmap = bin_map(samples, args.pixel_arcmin, args.half_width_arcmin)
    snr1 = snr_level_db(bmap, 1.0)
    acc1 = snr_level_db(bmap, ACCURACY_1DB_SNR)

    import matplotlib.pyplot as plt

    db = bmap.value_db
    db_plot = _filled_db(bmap)
    hdul = _hdu_list(
        bmap,
        {
            "NOISE": (bmap.noise, "peak"),
            "BEAM_DB": (db, "dB"),
            "HITS": (bmap.hits.astype(np.int32), "samples"),
        },
        __version__,
    )
    hdul[0].header["SNR1_DB"] = (snr1, "beam level where S/N = 1 (dB)")
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    shown = [lv for lv in CONTOUR_DB if lv > snr_level_db(bmap, 3.0)]  # S/N > 3 contours
    _contour_panel(
        axes[0],
        bmap.u_arcmin,
        bmap.v_arcmin,
        db_plot,
        f"recovered beam (dB), {len(samples)} TOD(s); S/N = 1 at {snr1:.1f} dB",
        levels=shown or CONTOUR_DB[:1],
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
    for ax in axes:
        ax.set_xlim(-PLOT_HALF_WIDTH_ARCMIN, PLOT_HALF_WIDTH_ARCMIN)
        ax.set_ylim(-PLOT_HALF_WIDTH_ARCMIN, PLOT_HALF_WIDTH_ARCMIN)
    fig.tight_layout()

    summary = {
        "beaminfer_version": __version__,
        "command": "shape",
        "inputs": [
            {
                "path": s.path,
                "sha256": sha256_file(s.path),
                "event": str(s.attrs.get("event", "")),
                "seed": int(s.attrs.get("seed", -1)),
                "r_k_mk": s.r_k_mk,
                "centre": [s.x0, s.y0],
                "normalisation": s.source,
            }
            for s in samples
        ],
        "same_optics": bool(args.same_optics),
        "fit_file": args.fit,
        "pixel_arcmin": bmap.pixel_arcmin,
        "map_shape": list(bmap.value.shape),
        "centre": [bmap.x0, bmap.y0],
        "pixels_with_data": int(np.sum(bmap.hits > 0)),
        "median_noise_peak": float(np.nanmedian(bmap.noise)),
        "snr1_level_db": snr1,
        "accuracy_1db_level_db": acc1,
    }

    cmp_products = None
    if cmp_fit is not None:
        uu, vv = np.meshgrid(bmap.u_arcmin, bmap.v_arcmin, indexing="xy")
        xt = bmap.x0 + uu * np.pi / 10800
        yt = bmap.y0 + vv * np.pi / 10800
        j_fit = gaussian_beam_model(cmp_fit, xt, yt)
        fit_db = 10 * np.log10(np.maximum(j_fit, 1e-30))
        extra = {"FIT": (j_fit, "peak"), "DATA_MINUS_FIT": (bmap.value - j_fit, "peak")}
        first = samples[0].attrs
        has_true = str(first.get("beam_kind", "")) == "grid"
        ncols = 3 if has_true else 1
        fig2, ax2 = plt.subplots(1, ncols, figsize=(5.5 * ncols, 5), squeeze=False)
        ax2 = ax2[0]
        _contour_panel(
            ax2[0],
            bmap.u_arcmin,
            bmap.v_arcmin,
            db_plot,
            "recovered (black) vs fit (red), dB",
            levels=shown or CONTOUR_DB[:1],
            colors="k",
            linewidths=0.8,
        )
        _contour_panel(
            ax2[0],
            bmap.u_arcmin,
            bmap.v_arcmin,
            fit_db,
            ax2[0].get_title(),
            levels=shown or CONTOUR_DB[:1],
            colors="r",
            linewidths=0.8,
            linestyles="dashed",
        )
        cmp_summary = {"fit_file": args.compare_fit, "model": cmp_fit.get("model")}
        if has_true:
            true = _true_grid_beam(first)
            fine = TRUE_STEP_ARCMIN * np.arange(
                -PLOT_HALF_WIDTH_ARCMIN,
                PLOT_HALF_WIDTH_ARCMIN + 0.5 * TRUE_STEP_ARCMIN,
                TRUE_STEP_ARCMIN,
            )
            fu, fv = np.meshgrid(fine, fine, indexing="xy")
            fx = bmap.x0 + fu * np.pi / 10800
            fy = bmap.y0 + fv * np.pi / 10800
            j_fine = gaussian_beam_model(cmp_fit, fx, fy)
            fine_db = 10 * np.log10(np.maximum(j_fine, 1e-30))
            j_true = true.response(fx, fy)
            # the true beam normalised to its own peak, as the fitted Gaussian is
            true_db = 10 * np.log10(np.maximum(j_true, 1e-30))
            resid = j_true - j_fine
            _contour_panel(
                ax2[1],
                fine,
                fine,
                true_db,
                "true beam (black) vs fit (red), dB",
                colors="k",
                linewidths=0.8,
            )
            _contour_panel(
                ax2[1],
                fine,
                fine,
                fine_db,
                ax2[1].get_title(),
                colors="r",
                linewidths=0.8,
                linestyles="dashed",
            )
            lim = float(np.max(np.abs(resid)))
            im2 = ax2[2].imshow(
                resid,
                origin="lower",
                cmap="RdBu_r",
                vmin=-lim,
                vmax=lim,
                extent=(fine[0] - 0.5, fine[-1] + 0.5, fine[0] - 0.5, fine[-1] + 0.5),
            )
            fig2.colorbar(im2, ax=ax2[2], label="true - fit (units of the peak)")
            ax2[2].set_title("residual true beam - fitted Gaussian", fontsize=9)
            inside = j_true >= 10 ** (-2.0)
            cmp_summary.update(
                {
                    "true_beam_source": str(first.get("grid_source", "")),
                    "max_abs_residual_peak": lim,
                    "rms_residual_above_-20db_peak": float(np.sqrt(np.mean(resid[inside] ** 2))),
                    "max_abs_residual_above_-20db_peak": float(np.max(np.abs(resid[inside]))),
                }
            )
        for ax in ax2:
            ax.set_xlim(-PLOT_HALF_WIDTH_ARCMIN, PLOT_HALF_WIDTH_ARCMIN)
            ax.set_ylim(-PLOT_HALF_WIDTH_ARCMIN, PLOT_HALF_WIDTH_ARCMIN)
        fig2.tight_layout()
        hdul2 = _hdu_list(bmap, extra, __version__)
        if has_true:
            hdul2.extend(_fine_hdus(fine, bmap, j_true, j_fine))
        cmp_products = (hdul2, fig2)
        summary["compare_fit"] = cmp_summary

    _write_fits(out / "shape_map.fits", hdul, True)
    _savefig(fig, out / "shape_map.png", True)
    plt.close(fig)
    if cmp_products is not None:
        _write_fits(out / "shape_compare_fit.fits", cmp_products[0], True)
        _savefig(cmp_products[1], out / "shape_compare_fit.png", True)
        plt.close(cmp_products[1])
    write_json_atomic(out / "shape_summary.json", summary, force=True)
    print(f"S/N = 1 at {snr1:.2f} dB; 1-dB accuracy down to {acc1:.2f} dB")
    for n in names:
        print(out / n)
    return 0
