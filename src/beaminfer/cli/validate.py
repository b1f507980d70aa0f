"""``beaminfer validate``: simulation-based calibration and interval coverage on Dask."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import COUNT, COUNT0, POS, SEED


def add_parser(sub) -> None:
    """Add the ``validate`` command to the ``sub`` subparsers."""
    from beaminfer.beams import registry
    from beaminfer.cli.noise_options import add_noise_options

    p = sub.add_parser(
        "validate",
        help="SBC or coverage ensemble of simulate + NUTS, on a local or remote Dask cluster",
        description="Per simulation: the true beam from the prior (--mode sbc) or the scenario's "
        "(--mode coverage), a simulated transit, NUTS, the ranks of the true values among thinned "
        "draws, 50/68/95% coverage, R-hat, ESS: OUT/sims/ (a rerun skips finished ones), then "
        "OUT/validation.nc, .png and .md. Without --scheduler a LocalCluster is started.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--mode", choices=("sbc", "coverage"), default="sbc")
    p.add_argument("--n-sims", type=COUNT, default=200, help="number of simulations")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:PORT")
    p.add_argument("--workers", type=COUNT0, default=0, help="LocalCluster workers (0: per core)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--model", choices=registry.choices(wings=False), default="elliptical")
    p.add_argument("--chains", type=COUNT, default=2)
    p.add_argument("--draws", type=COUNT, default=500, help="draws per chain")
    p.add_argument("--warmup", type=COUNT0, default=300)
    p.add_argument("--ranks", type=COUNT, default=99, help="L, thinned draws per simulation")
    p.add_argument("--seed", type=SEED, default=0, help="ensemble seed")
    p.add_argument(
        "--noise-scale-in-likelihood",
        type=POS,
        default=1.0,
        help="multiply the likelihood's noise sigma (0.5: a deliberately miscalibrated model)",
    )
    add_noise_options(p)
    p.add_argument(
        "--dashboard", default="127.0.0.1:0", help="HOST:PORT ('none': off; 0.0.0.0:8787)"
    )
    p.add_argument("--batch", type=COUNT, default=8, help="simulations per task (1: unbatched)")
    p.add_argument("--nuts-batch", type=COUNT0, default=0, help="NUTS fits per program (0: auto)")
    p.add_argument("--threads-per-worker", type=COUNT, default=1, help="LocalCluster task threads")
    p.add_argument("--worker-timeout", type=POS, default=60.0, help="s without any worker")
    p.add_argument("--force", action="store_true", help="discard another ensemble's results")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the ensemble of ``args``, write its report and print the verdicts; exit code 0."""
    from beaminfer.config.scenario import load
    from beaminfer.products.calibration.config import EnsembleConfig
    from beaminfer.workflow.validate.command import summary_text, validate

    cfg = EnsembleConfig(
        scenario_toml=load(args.scenario).text,
        mode=args.mode,
        model=args.model,
        n_sims=args.n_sims,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        n_ranks=args.ranks,
        seed=args.seed,
        noise_scale_in_likelihood=args.noise_scale_in_likelihood,
        noise=args.noise,
    )
    summary = validate(
        cfg,
        args.out,
        scheduler=args.scheduler,
        n_workers=args.workers,
        progress=not args.quiet,
        force=args.force,
        batch=args.batch,
        nuts_batch=args.nuts_batch or None,
        dashboard_address=None if args.dashboard.lower() == "none" else args.dashboard,
        worker_timeout_s=args.worker_timeout,
        threads_per_worker=args.threads_per_worker,
    )
    print(summary_text(summary, args.out))
    return 0
