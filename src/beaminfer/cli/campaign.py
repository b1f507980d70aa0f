"""``beaminfer campaign``: every detector of a focal plane, simulated and sampled on Dask."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import COUNT, COUNT0, FRACTION, ORDER_CAP, POS, SEED


def add_parser(sub) -> None:
    """Register ``beaminfer campaign``."""
    from beaminfer.beams import registry

    p = sub.add_parser(
        "campaign",
        help="every detector of a focal plane: simulate its transits, fit them jointly, NUTS, "
        "T_b per channel, on Dask",
        description="For every detector of FOCALPLANE (a focal-plane TOML file, or the name "
        "of a shipped one: lfi), simulate (or, with --tods, read) all the scenario's "
        "transits with the detector's beam, centre, noise and sample rate, fit them "
        "jointly (one beam, one r_k per transit) and sample the posterior with NUTS. Each "
        "detector's result goes to OUT/detectors/NAME.json as it finishes (a rerun skips "
        "detectors whose inputs are unchanged); then OUT/results.csv and results.nc, "
        "channels.json (T_b per planet and channel, with its budget) and focalplane.html. "
        "Without --scheduler a LocalCluster with one worker per core is started.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("focalplane", help="focal-plane TOML file (or 'lfi')")
    p.add_argument("--scenario", default=None, help="campaign scenario (default: LFI campaign)")
    p.add_argument("--detectors", nargs="+", default=(), help="detector or channel names")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:PORT")
    p.add_argument("--workers", type=COUNT0, default=0, help="LocalCluster workers (0: per core)")
    p.add_argument("--batch", type=COUNT, default=8, help="detectors per Dask task (fit together)")
    p.add_argument("--out", required=True, help="output folder")
    kinds = registry.choices(auto=True)
    p.add_argument("--model", choices=kinds, default="elliptical", help="beam model, per detector")
    p.add_argument("--order-cap", type=ORDER_CAP, default=registry.MAX_ORDER, help="auto: LOO cap")
    p.add_argument(
        "--noise",
        choices=("auto", "white", "correlated"),
        default="auto",
        help="auto: simulate each detector's 1/f noise, fit it with the correlated likelihood "
        "where f_knee > 0; white: white noise only (f_knee ignored); with --tods the fit's model",
    )
    p.add_argument("--tods", default=None, help="imported TODs: TODS/NAME/<planet>_<n>.nc")
    p.add_argument(
        "--write-scenarios",
        action="store_true",
        help="write OUT/scenarios/NAME.toml (each detector's scenario and seed, for beaminfer "
        "simulate) and stop",
    )
    p.add_argument("--chains", type=COUNT, default=4)
    p.add_argument("--draws", type=COUNT, default=1000, help="draws per chain")
    p.add_argument("--warmup", type=COUNT0, default=300)
    p.add_argument("--seed", type=SEED, default=0, help="campaign seed")
    p.add_argument("--calibration", type=FRACTION, default=0.01, help="channel calibration error")
    p.add_argument("--dashboard", default="127.0.0.1:0", help="dashboard HOST:PORT or 'none'")
    p.add_argument("--worker-timeout", type=POS, default=60.0, help="s without any worker")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the campaign of ``args`` and print its summary; exit code 0."""
    from beaminfer.workflow.campaign.command import (
        campaign,
        make_config,
        summary_text,
        write_scenarios,
    )

    keys = ("detectors", "chains", "draws", "warmup", "model", "seed", "noise", "tods", "order_cap")
    cfg = make_config(args.focalplane, args.scenario, **{k: getattr(args, k) for k in keys})
    if args.write_scenarios:
        print("\n".join(str(p) for p in write_scenarios(cfg, args.out)))
        return 0
    summary = campaign(
        cfg,
        args.out,
        calibration=args.calibration,
        scheduler=args.scheduler,
        n_workers=args.workers,
        batch_size=args.batch,
        progress=not args.quiet,
        dashboard_address=None if args.dashboard.lower() == "none" else args.dashboard,
        worker_timeout_s=args.worker_timeout,
    )
    print(summary_text(summary))
    return 0
