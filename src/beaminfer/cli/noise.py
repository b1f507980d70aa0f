"""``beaminfer noise``: white level, f_knee and slope from a TOD's off-beam samples."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import POS


def add_parser(sub) -> None:
    """Add the ``noise`` sub-command to ``sub`` (an argparse sub-parsers object)."""
    p = sub.add_parser(
        "noise",
        help="estimate the white level, f_knee and slope of the noise of TODs",
        description="Fit the white rms per sample, the knee frequency and the slope of the "
        "raw 1/f PSD P(f) = P_w (1 + (f_knee/f)^slope) to the samples that lie outside a "
        "radius from the nominal beam centre (and are unflagged). beaminfer's ring and "
        "every-circle TODs: a block-composite Gaussian likelihood of the wholly off-beam "
        "rings, inverse-Hessian errors; any other full-rate TOD (imported): a Whittle fit "
        "to the Welch periodogram of the off-beam runs (segmented at gaps), Fisher errors. "
        "Writes noise_<tod stem>.json (beside the TOD unless --out). See docs/noise.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("tods", nargs="+", help="TOD netCDF file(s)")
    p.add_argument("--out", default=None, help="output directory (default: each TOD's)")
    p.add_argument(
        "--radius-arcmin",
        type=POS,
        default=None,
        help="off-beam radius from the nominal beam centre (default: 6 sigma_+ of a "
        "simulated Gaussian beam; required for other TODs)",
    )
    p.add_argument(
        "--method",
        choices=("auto", "blocks", "welch"),
        default="auto",
        help="blocks (ring / every-circle TODs of beaminfer) or welch (any full-rate TOD); "
        "auto picks by the TOD",
    )
    p.add_argument(
        "--prior-sigma-arcmin",
        type=float,
        default=None,
        help="without a true beam and --radius-arcmin: the radius is 9 x this beam sigma",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``beaminfer noise`` with parsed arguments; the exit code."""
    from beaminfer.products.noise import format_noise, make_noise

    for path, est in make_noise(
        args.tods,
        args.out,
        radius_arcmin=args.radius_arcmin,
        force=args.force,
        method=args.method,
        prior_sigma_arcmin=args.prior_sigma_arcmin,
    ):
        print(format_noise(path, est))
    return 0
