"""``beaminfer window``: the beam window function B_l with credible bands."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from beaminfer.cli.args import COUNT0, FRACTION, LMAX, NONNEG, SEED


def add_parser(subparsers) -> None:
    """Register ``beaminfer window``."""
    p = subparsers.add_parser(
        "window",
        help="beam window function B_l^2 with credible bands, from beam posteriors",
        description="For each posterior draw, the azimuthally symmetrised window B_l of the "
        "main beam (B_0 = 1; optionally with a sidelobe fraction f_sl: (1 - f_sl) B_l for "
        "l >= 1); the median and 68/95 % bands of B_l and B_l^2, sd(B_l^2)/B_l^2 and the "
        "leading eigenmodes of cov(B_l), and a simultaneous 95 % band of B_l^2 (95 % of the "
        "draws inside at every l at once). Writes window.fits, window.csv, window.png, "
        "window.txt and window.json. See docs/window.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "posteriors",
        nargs="+",
        metavar="POSTERIOR.nc",
        help="posterior files of one beam fit (pooled), or with --stack or --envelope one "
        "per beam model",
    )
    how = p.add_mutually_exclusive_group()
    how.add_argument(
        "--stack",
        action="store_true",
        help="the posteriors are alternative beam models of one data set: the window of "
        "their mixture, weighted by LOO stacking (arviz.compare method='stacking')",
    )
    how.add_argument(
        "--envelope",
        action="store_true",
        help="the posteriors are alternative beam models of one data set: the union of "
        "their bands (what run --model auto writes for its LOO-equivalent models)",
    )
    lmax_help = "largest multipole (>= 2; written as asked, warned if B_l^2 > 1e-3 there)"
    p.add_argument("--lmax", type=LMAX, required=True, help=lmax_help)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--sidelobe-fraction", type=FRACTION, help="f_sl (None: main beam only)")
    p.add_argument("--sidelobe-rel-error", type=NONNEG, help="1-sigma relative error of f_sl")
    p.add_argument("--modes", type=COUNT0, default=5, help="covariance eigenmodes to write")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the f_sl (and --stack) draws")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``beaminfer window``."""
    from beaminfer.products.combine.envelope import EnvelopeModels
    from beaminfer.products.combine.stacking import StackedModels
    from beaminfer.products.window.lmax import lmax_warning
    from beaminfer.products.window.products import window_products

    step = StackedModels() if args.stack else EnvelopeModels() if args.envelope else None
    paths = window_products(
        args.posteriors,
        args.out,
        step,
        lmax=args.lmax,
        sidelobe_fraction=args.sidelobe_fraction,
        sidelobe_rel_error=args.sidelobe_rel_error,
        force=args.force,
        n_modes=args.modes,
        seed=args.seed,
    )
    for path in paths:
        print(f"wrote {path}")
    if (warning := lmax_warning(paths[-1])) is not None:
        print(f"beaminfer window: warning: {warning}", file=sys.stderr)
    return 0
