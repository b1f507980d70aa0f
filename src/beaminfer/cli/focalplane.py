"""``beaminfer focalplane synth|imo``: a synthetic focal plane of N detectors, or the
detectors of an IMO JSON file (litebird_sim's instrument-model layout)."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import SEED, count


def add_parser(sub) -> None:
    """Register ``beaminfer focalplane``."""
    p = sub.add_parser(
        "focalplane",
        help="focal-plane files: a synthetic plane of N detectors (synth), or an IMO's (imo)",
        description="synth: N detectors spread over an annulus 2.5-5.5 deg off the boresight, "
        "in LFI-like 30/44/70 GHz channels taken in turn, FWHM and ellipticity scattered by 3 % "
        "and the beam orientation uniform (seeded); written as a focal-plane TOML file for "
        "beaminfer campaign. imo IMO.json[.gz]: the detectors of an IMO flat file "
        "(litebird_sim's layout: entities, quantities, data_files, releases), selected by "
        "--channel and --detector; each centre from its quaternion, the NET converted from "
        "uK_CMB to uK_RJ at the band centre (docs/campaign.md).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("action", choices=("synth", "imo"))
    p.add_argument("imo", nargs="?", default="", help="imo: the IMO JSON file (.json, .json.gz)")
    p.add_argument("--n", type=count(1, 100_000), default=None, help="synth: number of detectors")
    p.add_argument(
        "--channel", action="append", default=[], help="imo: keep this channel (repeatable)"
    )
    p.add_argument(
        "--detector", action="append", default=[], help="imo: keep this detector (repeatable)"
    )
    p.add_argument("--release", default="", help="imo: release tag (default: the last)")
    p.add_argument("--seed", type=SEED, default=0)
    p.add_argument("--out", required=True, help="focal-plane TOML file to write")
    p.add_argument("--force", action="store_true", help="overwrite OUT")
    # --out is a file, not a folder: nothing to claim
    p.set_defaults(out_folder=lambda args: None, func=run)


def run(args) -> int:
    """Write the synthetic or the IMO's plane; prints its path."""
    from beaminfer.errors import BeamInferError

    if args.action == "imo":
        from beaminfer.ingest.imo import write_imo_focal_plane

        if not args.imo:
            raise BeamInferError("focalplane imo: give the IMO JSON file")
        out = write_imo_focal_plane(
            args.imo,
            args.out,
            force=args.force,
            channels=tuple(args.channel),
            detectors=tuple(args.detector),
            release=args.release,
        )
        print(out)
        return 0
    from beaminfer.workflow.campaign.synthetic import write_synthetic

    if args.n is None:
        raise BeamInferError("focalplane synth: give --n N")
    print(write_synthetic(args.out, args.n, seed=args.seed, force=args.force))
    return 0
