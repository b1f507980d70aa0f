"""``beaminfer simulate``: write the planet-transit TOD of a scenario."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import SEED


def add_parser(sub) -> None:
    """Register ``beaminfer simulate``."""
    p = sub.add_parser(
        "simulate",
        help="simulate planet transits and write one TOD file per transit",
        description="Simulate the planet transits a scenario asks for (targets.planets x "
        "targets.transits) and write one netCDF TOD file per transit, named "
        "<planet>_<n>.nc, in --out, and the input beam's true window function B_l "
        "(beam_window_true.fits, .csv). Each TOD file holds time, ring index, spin phase, the "
        "planet's direction cosines x_T, y_T, its distance, signal, noise, total and flags, "
        "with the true parameters, the scenario text, the seed and the package version as "
        "attributes. See docs/scenarios.md for the scenario keys.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file (see models/)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--seed",
        type=SEED,
        default=None,
        help="random seed (noise, pointing errors); default: the scenario's seed",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing TOD files")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run, identity=("scenario", "seed"))


def run(args) -> int:
    """Run ``beaminfer simulate``."""
    from beaminfer.config.scenario import load
    from beaminfer.workflow.interrupt import Interrupt
    from beaminfer.workflow.simulation import simulate_products

    sc = load(args.scenario)
    if args.seed is not None and args.seed < 0:
        from beaminfer.errors import ScenarioError

        raise ScenarioError("--seed must be >= 0")
    with Interrupt() as interrupt:  # an interrupt a library swallows still stops it
        paths = simulate_products(
            sc,
            args.out,
            seed=args.seed,
            force=args.force,
            progress=not args.quiet,
            check=interrupt.check,
        )
    for path in paths:
        print(path)
    return 0
