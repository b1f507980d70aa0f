"""``beaminfer budget``: the planet's brightness temperature with its full error budget."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaminfer.errors import BeamInferError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "budget",
        help="planet brightness temperature T_b with a full error budget",
        description="Push beam posteriors forward to T_b = c r_k <d>^2 Omega_main / "
        "((1 - f_sl) A), draw by draw with the calibration, the sidelobe fraction, the "
        "planet radii and the ephemeris distance, and tabulate each source's share of the "
        "variance of ln T_b. Writes budget.json, budget.csv and budget_shares.png. "
        "See docs/budget.md.",
    )
    p.add_argument("posteriors", nargs="+", metavar="POSTERIOR.nc", help="ArviZ posterior files")
    p.add_argument(
        "--calibration",
        type=float,
        default=0.01,
        help="1-sigma relative calibration error (default 0.01: 1 %%)",
    )
    p.add_argument(
        "--calibration-factor",
        type=float,
        default=1.0,
        help="central calibration correction, true/assumed temperature scale (default 1)",
    )
    p.add_argument(
        "--sidelobe-fraction",
        type=float,
        default=0.025,
        help="fraction of the beam power outside the main beam, f_sl (default 0.025)",
    )
    p.add_argument(
        "--sidelobe-rel-error",
        type=float,
        default=0.3,
        help="1-sigma relative error of f_sl (default 0.3: 30 %%)",
    )
    p.add_argument(
        "--radius-error-scale",
        type=float,
        default=1.0,
        help="multiply the IAU planet-radius errors by this (0 switches them off)",
    )
    p.add_argument(
        "--distance-error-km",
        type=float,
        default=None,
        help="1-sigma error of the mean planet distance (default: the ephemeris's figure)",
    )
    p.add_argument(
        "--disc",
        choices=("oblate", "paper"),
        default=None,
        help="disc area pi R_eq R_pol (oblate) or pi R_eq^2 (paper); default: as the data",
    )
    p.add_argument(
        "--same-tb",
        action="store_true",
        help="the planet's T_b is the same at each transit: also give a combined T_b per planet",
    )
    p.add_argument(
        "--exclude",
        nargs="+",
        default=[],
        metavar="SOURCE",
        choices=("beam", "calibration", "sidelobe", "radii", "distance"),
        help="hold these sources at their central values (what-if budgets)",
    )
    p.add_argument(
        "--preset",
        choices=("paper", "planck", "all", "none"),
        default="all",
        help="reference T_b to compare with: the paper's assumed values, the Planck 2015 "
        "measurements, both (default) or none",
    )
    p.add_argument("--n-mc", type=int, default=1 << 18, help="Monte Carlo draws (default 2^18)")
    p.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output folder (default: beside the first posterior)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from beaminfer.formats.files import refuse_existing
    from beaminfer.science.budget import (
        OUTPUT_NAMES,
        budget_from_posteriors,
        format_budget,
        write_budget,
    )

    presets = {"all": ("paper", "planck"), "none": ()}.get(args.preset, (args.preset,))
    out = args.out if args.out is not None else Path(args.posteriors[0]).parent
    if out.exists() and not out.is_dir():
        raise BeamInferError(f"--out: not a folder: {out}")
    refuse_existing([out / name for name in OUTPUT_NAMES], args.force)
    result = budget_from_posteriors(
        args.posteriors,
        calibration=args.calibration,
        calibration_factor=args.calibration_factor,
        sidelobe_fraction=args.sidelobe_fraction,
        sidelobe_rel_error=args.sidelobe_rel_error,
        radius_error_scale=args.radius_error_scale,
        distance_error_km=args.distance_error_km,
        disc=args.disc,
        same_tb=args.same_tb,
        exclude=args.exclude,
        presets=presets,
        n_mc=args.n_mc,
        seed=args.seed,
    )
    print(format_budget(result), end="")
    for path in write_budget(result, out, force=args.force):
        print(f"wrote {path}")
    return 0
