"""``beaminfer straylight SCENARIO.toml --nside 128 --out DIR``: Sun/Earth/Moon straylight maps."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import count


def add_parser(subparsers) -> None:
    """Register the ``straylight`` sub-command."""
    p = subparsers.add_parser(
        "straylight",
        help="straylight maps of the Sun, Earth and Moon through the far sidelobes (Sect. 4)",
        description=(
            "Simulate a year of observations through a full 4 pi pattern and write HEALPix "
            "maps (RING, ecliptic) of the averaged Sun, Earth, Moon and total straylight, "
            "a hit map, mollview plots and a JSON summary."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file (its [straylight] table is read)")
    p.add_argument("--nside", type=count(1, 8192), default=None, help="HEALPix nside (default 128)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument(
        "--precession",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="precess the spin axis about the anti-solar direction (default: the scenario's)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the straylight simulation described by ``args`` (see :func:`add_parser`)."""
    from beaminfer.studies.straylight.run import run_straylight

    products = run_straylight(
        args.scenario,
        args.out,
        nside=args.nside,
        precession=args.precession,
        force=args.force,
    )
    results = products.summary["results"]
    tot = results["maps"]["total"]
    print(
        f"straylight ({products.strategy}): max {tot['max_uk']:.4g} uK, rms "
        f"{tot['rms_uk']:.4g} uK over {results['observed_sky_fraction']:.3f} of the sky; "
        f"{results['n_samples']} samples in {products.wall_s:.1f} s; outputs in {args.out}"
    )
    return 0
