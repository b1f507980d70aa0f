"""``beaminfer compare``: PSIS-LOO (leave one ring out) comparison of beam posteriors."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub) -> None:
    """Register ``beaminfer compare``."""
    p = sub.add_parser(
        "compare",
        help="compare beam models' posteriors by PSIS-LOO (leave one ring out)",
        description="PSIS-LOO of each posterior's per-ring log-likelihood (ArviZ loo and "
        "compare): prints the table (elpd_loo, se, d_loo, dse, weight, p_loo, Pareto-k "
        "warning and max k) and the model the selection rule keeps, and writes "
        "compare.csv and compare.json (version, inputs with sha256). See docs/inference.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("posteriors", nargs="+", help="posterior_<model>.nc files of the same TODs")
    p.add_argument("--out", default=None, help="output directory (default: the first's)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run, out_folder=out_dir)


def out_dir(args) -> Path:
    """The output folder: ``--out``, else the first posterior's folder."""
    return Path(args.out) if args.out else Path(args.posteriors[0]).parent


def run(args) -> int:
    """Run ``beaminfer compare``."""
    from beaminfer.products.compare import compare_files, format_table

    comparison, paths = compare_files(args.posteriors, out_dir(args), force=args.force)
    print(format_table(comparison), end="")
    for path in paths:
        print(path)
    return 0
