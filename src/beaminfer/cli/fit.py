"""``beaminfer fit``: MAP / least-squares beam fit with Hessian errors and chi2/DOF."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaminfer.beams import registry
from beaminfer.cli.noise_options import add_noise_options, noise_kwargs

#: The beam models ``--model`` offers (hermite<n>: the Gaussian times a Gauss-Hermite series).
MODELS = registry.KINDS


def add_common(p) -> None:
    """Add the arguments ``fit`` and ``sample`` share: TODs, model, priors, output."""
    p.add_argument(
        "tods",
        nargs="+",
        help="TOD netCDF file(s); several = a joint fit sharing the beam, each with its own r_k",
    )
    p.add_argument(
        "--model",
        choices=MODELS,
        default="elliptical",
        help="beam model (hermite<n>: Gauss-Hermite series of order n; hermite<n>w: plus a "
        "free radial wing profile)",
    )
    p.add_argument(
        "--pointing",
        action="store_true",
        help="fit one spin-axis offset (2 components) per pointing period",
    )
    p.add_argument(
        "--smearing", action="store_true", help="model rotation smearing within each sample"
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="take the [priors] of this scenario (default: the TOD's own scenario)",
    )
    p.add_argument("--out", default=None, help="output directory (default: the first TOD's)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    add_noise_options(p, estimates=True)


def add_parser(sub) -> None:
    """Register ``beaminfer fit``."""
    p = sub.add_parser(
        "fit",
        help="MAP fit of a beam model with Hessian errors and chi2/DOF",
        description="Regularised least-squares (MAP) fit of a beam model (elliptical, circular, "
        "hermite<n>: the elliptical Gaussian times a Gauss-Hermite series of order n) "
        "to one or more transit TODs. Prints a table like the paper's Table 2 and "
        "writes fit_<model>[_pointing].json (values, Hessian errors, chi2, DOF, inputs).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_common(p)
    p.set_defaults(func=run, out_folder=out_dir)


def out_dir(args) -> Path:
    """The output folder: ``--out``, else the first TOD's folder."""
    return Path(args.out) if args.out else Path(args.tods[0]).parent


def run(args) -> int:
    """Run ``beaminfer fit``."""
    from beaminfer.workflow.sample import fit_products

    path = fit_products(
        args.tods,
        args.model,
        out_dir(args),
        pointing=args.pointing,
        smearing=args.smearing,
        scenario=args.scenario,
        force=args.force,
        **noise_kwargs(args),
    )
    print(path)
    return 0
