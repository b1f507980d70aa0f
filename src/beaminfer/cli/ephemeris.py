"""``beaminfer ephemeris``: a scenario's planet track and predicted transit times."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    """Register ``beaminfer ephemeris``."""
    p = sub.add_parser(
        "ephemeris",
        help="the planets seen from the scenario's spacecraft and the predicted transits",
        description="Write OUT (CSV): per planet, on a time grid over the mission, the "
        "apparent direction seen from the scenario's spacecraft (ICRS RA/Dec, ecliptic "
        "longitude/latitude), the distance, the angle from the spin axis and the ring; and "
        "OUT's <stem>_transits.csv: the predicted transit times of each detector (the "
        "scenario's beam, or every detector of --focalplane). Both record the beaminfer "
        "version and the scenario. See docs/ephemeris.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", required=True, help="CSV file of the planet track")
    p.add_argument("--step-h", type=float, default=1.0, help="time step of the track (hours)")
    p.add_argument("--planet", nargs="+", default=None, help="planets (default: the targets)")
    p.add_argument("--focalplane", default=None, help="focal-plane TOML: its detectors' transits")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.set_defaults(func=run, out_folder=lambda args: None)  # --out is a file


def run(args) -> int:
    """Run ``beaminfer ephemeris``."""
    from beaminfer.config import focalplane
    from beaminfer.config.scenario import load
    from beaminfer.workflow.ephemeris import write_ephemeris

    sc = load(args.scenario)
    fp = focalplane.load(args.focalplane) if args.focalplane else None
    paths = write_ephemeris(
        sc, args.out, step_h=args.step_h, planets=args.planet, focalplane=fp, force=args.force
    )
    for path in paths:
        print(path)
    return 0
