"""``beaminfer export``: the beam as b_lm, maps and a record, for other pipelines."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaminfer.cli.args import COUNT, COUNT0, LMAX, SEED


def add_parser(subparsers) -> None:
    """Register ``beaminfer export``."""
    p = subparsers.add_parser(
        "export",
        help="the beam for other pipelines: b_lm (healpy alm FITS), beam maps, a record",
        description="From a run directory (its window.json names the posterior and lmax): "
        "b_lm of the posterior-mean beam and of N posterior draws as healpy alm FITS "
        "(healpy.read_alm; l, m healpy ordering, m >= 0, intensity only, psi = 0 along the "
        "beam frame's x_B), the mean beam on a cut-sky HEALPix grid about the pole and as a "
        "GRASP uv grid, and beam_record.json (FWHM, ellipticity, psi in beaminfer's and "
        "litebird_sim's conventions, solid angle, centroid: posterior mean, sd, 68/95 %% "
        "intervals). Writes blm_mean.fits, blm_draws.fits, beam_map_healpix.fits, "
        "beam_map.grd and beam_record.json. See docs/pipelines.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("run_dir", type=Path, nargs="?", metavar="RUN_DIR", help="a run directory")
    p.add_argument(
        "--posterior", type=Path, nargs="+", default=None, help="posterior files instead"
    )
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="(RUN_DIR/export)")
    p.add_argument("--lmax", type=LMAX, default=None, help="band limit (the run window's)")
    p.add_argument("--mmax", type=COUNT0, default=None, help="largest m (None: the beam's need)")
    p.add_argument("--draws", type=COUNT, default=100, help="posterior draws whose b_lm to write")
    p.add_argument("--mean-draws", type=COUNT, default=1000, help="draws the mean b_lm averages")
    p.add_argument("--nside", type=int, default=None, help="HEALPix map nside (FWHM/10 pixels)")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the choice of draws")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run, out_folder=_out)


def _out(args) -> Path | None:
    """The output folder: --out, else RUN_DIR/export."""
    if args.out is not None:
        return args.out
    return None if args.run_dir is None else args.run_dir / "export"


def run(args: argparse.Namespace) -> int:
    """Run ``beaminfer export``."""
    from beaminfer.errors import BeamInferError
    from beaminfer.products.export.products import export_products

    if args.out is None and args.run_dir is None:
        raise BeamInferError("--out is required with --posterior (no RUN_DIR)")
    paths = export_products(
        _out(args),
        run_dir=None if args.posterior else args.run_dir,
        posteriors=args.posterior,
        lmax=args.lmax,
        mmax=args.mmax,
        n_draws=args.draws,
        mean_draws=args.mean_draws,
        seed=args.seed,
        nside=args.nside,
        force=args.force,
    )
    for path in paths:
        print(f"wrote {path}")
    return 0
