"""``beaminfer import``: turn another tool's TOD into beaminfer transit TODs."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import NONNEG, POS, number


def add_parser(sub) -> None:
    """Register ``beaminfer import`` (the module cannot be named ``import``)."""
    p = sub.add_parser(
        "import",
        help="import external TOD (generic netCDF, litebird_sim HDF5) as transit TODs",
        description="Read one detector's TOD from FILE... (FORMAT 'generic': beaminfer's "
        "netCDF exchange format; 'litebird': litebird_sim's HDF5 observations; several "
        "files or glob patterns make one timeline, put in time order, gaps and "
        "overlaps refused), find the planet's transits in the pointing stream, keep the "
        "samples in the patch around the beam centre (and within --radius-fwhm FWHM of it "
        "when the FWHM is known) and write one TOD per transit, "
        "<planet>_<n>_<detector>.nc, in --out, ready for fit, sample, shape and budget. "
        "See docs/ingest.md and docs/ephemeris.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("format", choices=("generic", "litebird"), help="input format")
    p.add_argument("file", nargs="+", help="input files or glob patterns ('day_*.nc')")
    p.add_argument("--detector", required=True, help="detector name")
    p.add_argument("--planet", default="jupiter", help="planet whose transits are kept")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--patch-half-width-deg", type=number(0.0, 90.0), default=4.15, help="patch half-width"
    )
    p.add_argument(
        "--radius-fwhm",
        type=NONNEG,
        default=5.0,
        help="keep the samples within this many FWHM of the beam centre (the files' FWHM "
        "or --fwhm-arcmin; 0: the patch alone)",
    )
    p.add_argument("--fwhm-arcmin", type=NONNEG, default=0.0, help="FWHM (default: the files')")
    p.add_argument("--radius-deg", type=NONNEG, default=None, help="the radius in deg instead")
    p.add_argument("--chunk-s", type=POS, default=3600.0, help="pointing-offset chunk (s)")
    p.add_argument("--gap-days", type=POS, default=5.0, help="gap that separates transits")
    p.add_argument("--max-gap-s", type=NONNEG, default=0.0, help="longest gap between files (s)")
    p.add_argument("--ephemeris", default="builtin", help="'builtin', a DE name or a kernel")
    p.add_argument(
        "--spacecraft-ephemeris",
        default=None,
        help="spacecraft state table (Horizons VECTORS, CSV, netCDF) for files without "
        "spacecraft positions",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing TOD files")
    p.set_defaults(
        func=run, identity=("format", "file", "detector", "planet", "spacecraft_ephemeris")
    )


def run(args) -> int:
    """Run ``beaminfer import``."""
    from beaminfer.ingest.timeline import import_timeline
    from beaminfer.workflow.interrupt import Interrupt

    with Interrupt() as interrupt:
        paths = import_timeline(
            args.format,
            args.file,
            args.detector,
            args.planet,
            args.out,
            radius_deg=args.radius_deg,
            half_width_deg=args.patch_half_width_deg,
            radius_fwhm=args.radius_fwhm,
            fwhm_arcmin=args.fwhm_arcmin,
            chunk_s=args.chunk_s,
            gap_days=args.gap_days,
            ephemeris=args.ephemeris,
            spacecraft_ephemeris=args.spacecraft_ephemeris,
            max_gap_s=args.max_gap_s,
            force=args.force,
            check=interrupt.check,
        )
    for path in paths:
        print(path)
    return 0
