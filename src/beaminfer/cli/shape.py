"""``beaminfer shape``: the main-beam map recovered directly from transit samples."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import POS


def add_parser(sub) -> None:
    """Add the ``shape`` sub-command to ``sub`` (an argparse sub-parsers object)."""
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
    p.add_argument("--pixel-arcmin", type=POS, default=5.0, help="map pixel size")
    p.add_argument(
        "--half-width-arcmin",
        type=POS,
        default=None,
        help="map half width (default: all)",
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


def run(args: argparse.Namespace) -> int:
    """Run ``beaminfer shape`` with parsed arguments; the exit code."""
    from beaminfer.products.shape import format_shape, make_shape

    result, paths = make_shape(
        args.tods,
        args.out,
        force=args.force,
        pixel_arcmin=args.pixel_arcmin,
        half_width_arcmin=args.half_width_arcmin,
        same_optics=args.same_optics,
        fit=args.fit,
        compare_fit=args.compare_fit,
    )
    print(format_shape(result), end="")
    for path in paths:
        print(path)
    return 0
