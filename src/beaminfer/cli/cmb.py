"""``beaminfer cmb-tod``: CMB-sky TODs through several beams and their differences (Sect. 3.3).

Reads the ``[cmb]`` table of a scenario TOML (all keys optional; see
docs/cmb_convolution.md), convolves one seeded CMB realisation with each beam
along the scan circles, and writes to ``--out``:

- ``cmb_tod.nc``: the TODs, their pairwise differences and the pointings;
- ``cmb_rms.json``: rms table with package version, seed, spectrum and scenario text;
- ``fig8_elliptical_minus_circular.png`` etc.: the differences, as the paper's Figs. 8-10.
"""

from __future__ import annotations

import argparse

from beaminfer.cli.args import COUNT, COUNT0, LMAX, SEED


def add_parser(subparsers) -> None:
    """Register ``cmb-tod``."""
    p = subparsers.add_parser(
        "cmb-tod",
        help="convolve a CMB sky with several beams along scan circles (paper Sect. 3.3)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML (its [cmb] table is read)")
    p.add_argument(
        "--beams",
        default="realistic,elliptical,circular",
        help="comma-separated beams among realistic, elliptical, circular",
    )
    p.add_argument("--circles", type=COUNT, default=None, help="number of scan circles (3)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--fits", default=None, help="JSON with fitted circular/elliptical Gaussians")
    p.add_argument("--seed", type=SEED, default=None, help="sky seed (overrides cmb.seed)")
    p.add_argument("--lmax", type=LMAX, default=None, help="band limit (overrides cmb.lmax)")
    p.add_argument("--mmax", type=COUNT0, default=None, help="beam azimuthal order (cmb.mmax)")
    p.add_argument("--nthreads", type=COUNT0, default=None, help="threads (cmb.nthreads)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``cmb-tod``; returns the exit status."""
    from beaminfer.studies.cmb.run import run_cmb_study

    products = run_cmb_study(
        args.scenario,
        args.out,
        beams=[n.strip() for n in args.beams.split(",") if n.strip()],
        circles=args.circles,
        fits=args.fits,
        seed=args.seed,
        lmax=args.lmax,
        mmax=args.mmax,
        nthreads=args.nthreads,
        force=args.force,
    )
    for key, val in products.rms_uk.items():
        print(f"rms {key}: {val:.3f} uK")
    print(f"wrote {len(products.paths)} files to {args.out}")
    return 0
