"""``beaminfer import``: turn another tool's TOD into beaminfer transit TODs."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import POS, number


def add_parser(sub) -> None:
    """Register ``beaminfer import`` (the module cannot be named ``import``)."""
    p = sub.add_parser(
        "import",
        help="import external TOD (generic netCDF, litebird_sim HDF5) as transit TODs",
        description="Read one detector's TOD from FILE (FORMAT 'generic': beaminfer's "
        "netCDF exchange format; 'litebird': litebird_sim's HDF5 observations), find the "
        "planet's transits in the pointing stream, keep the samples in the patch around the "
        "beam centre and write one TOD per transit, <planet>_<n>_<detector>.nc, in --out, "
        "ready for fit, sample, shape and budget. See docs/ingest.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("format", choices=("generic", "litebird"), help="input format")
    p.add_argument("file", help="input file")
    p.add_argument("--detector", required=True, help="detector name")
    p.add_argument("--planet", default="jupiter", help="planet whose transits are kept")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--patch-half-width-deg",
        type=number(0.0, 90.0),
        default=4.15,
        help="patch half-width",
    )
    p.add_argument(
        "--chunk-s",
        type=POS,
        default=3600.0,
        help="pointing-offset chunk without rings (s)",
    )
    p.add_argument("--gap-days", type=POS, default=5.0, help="gap that separates transits")
    p.add_argument("--ephemeris", default="builtin", help="'builtin' or a JPL kernel")
    p.add_argument("--force", action="store_true", help="overwrite existing TOD files")
    p.set_defaults(func=run, identity=("format", "file", "detector", "planet"))


def run(args) -> int:
    """Run ``beaminfer import``."""
    from beaminfer.ingest.convert import import_tod
    from beaminfer.ingest.read import read_external
    from beaminfer.workflow.interrupt import Interrupt

    ext = read_external(args.format, args.file, args.detector)
    with Interrupt() as interrupt:
        paths = import_tod(
            ext,
            args.planet,
            args.out,
            force=args.force,
            check=interrupt.check,
            half_width_deg=args.patch_half_width_deg,
            chunk_s=args.chunk_s,
            gap_days=args.gap_days,
            ephemeris=args.ephemeris,
        )
    for path in paths:
        print(path)
    return 0
