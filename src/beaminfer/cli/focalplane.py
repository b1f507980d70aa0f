"""``beaminfer focalplane synth``: write a synthetic focal plane of N detectors."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import SEED, count


def add_parser(sub) -> None:
    """Register ``beaminfer focalplane``."""
    p = sub.add_parser(
        "focalplane",
        help="focal-plane files: a synthetic plane of N detectors (synth)",
        description="synth: N detectors spread over an annulus 2.5-5.5 deg off the boresight, "
        "in LFI-like 30/44/70 GHz channels taken in turn, FWHM and ellipticity scattered by 3 % "
        "and the beam orientation uniform (seeded); written as a focal-plane TOML file for "
        "beaminfer campaign.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("action", choices=("synth",))
    p.add_argument("--n", type=count(1, 100_000), required=True, help="number of detectors")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--out", required=True, help="focal-plane TOML file to write")
    p.add_argument("--force", action="store_true", help="overwrite OUT")
    # --out is a file, not a folder: nothing to claim
    p.set_defaults(out_folder=lambda args: None, func=run)


def run(args) -> int:
    """Write the synthetic plane; prints its path."""
    from beaminfer.workflow.campaign.synthetic import write_synthetic

    print(write_synthetic(args.out, args.n, seed=args.seed, force=args.force))
    return 0
