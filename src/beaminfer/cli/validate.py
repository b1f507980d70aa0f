"""``beaminfer validate``: simulation-based calibration and interval coverage on Dask."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser(
        "validate",
        help="SBC or coverage ensemble of simulate + NUTS, on a local or remote Dask cluster",
        description="For each simulation draw the true beam from the prior (--mode sbc) or keep "
        "the scenario's (--mode coverage), simulate the transit, run NUTS and keep the rank of "
        "each true value among thinned draws, the 50/68/95%% interval coverage, R-hat and ESS. "
        "Results are written to OUT/sims/ one file per simulation as they finish (a rerun "
        "skips finished ones), and summarised in OUT/validation.nc, .png and .md. Without "
        "--scheduler a dask.distributed LocalCluster with one worker per core is started.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--mode", choices=("sbc", "coverage"), default="sbc")
    p.add_argument("--n-sims", type=int, default=200, help="number of simulations")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:PORT")
    p.add_argument("--workers", type=int, default=0, help="LocalCluster workers (0: one per core)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--model", choices=("elliptical", "circular"), default="elliptical")
    p.add_argument("--chains", type=int, default=2)
    p.add_argument("--draws", type=int, default=500, help="draws per chain")
    p.add_argument("--warmup", type=int, default=300)
    p.add_argument("--ranks", type=int, default=99, help="L, thinned draws per simulation")
    p.add_argument("--seed", type=int, default=0, help="ensemble seed")
    p.add_argument(
        "--noise-scale-in-likelihood",
        type=float,
        default=1.0,
        help="multiply the likelihood's noise sigma (0.5: a deliberately miscalibrated model)",
    )
    p.add_argument("--force", action="store_true", help="discard another ensemble's results")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from beaminfer.config.scenario import load
    from beaminfer.errors import BeamInferError
    from beaminfer.report.validation import write_report
    from beaminfer.science.validate.ensemble import EnsembleConfig, run_ensemble

    sc = load(args.scenario)
    if args.workers < 0:
        raise BeamInferError(f"--workers must be >= 0, got {args.workers}")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise BeamInferError(f"--scheduler must look like tcp://HOST:PORT, got {args.scheduler!r}")
    cfg = EnsembleConfig(
        scenario_toml=sc.text,
        mode=args.mode,
        model=args.model,
        n_sims=args.n_sims,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        n_ranks=args.ranks,
        seed=args.seed,
        noise_scale_in_likelihood=args.noise_scale_in_likelihood,
    )
    results = run_ensemble(
        cfg,
        Path(args.out),
        scheduler=args.scheduler,
        n_workers=args.workers or None,
        progress=not args.quiet,
        force=args.force,
    )
    summary = write_report(cfg, results, args.out)
    for name, s in summary["params"].items():
        print(
            f"{name:<10} chi2 p = {s['chi2']['p_value']:.3g}  "
            f"cov95 = {s['coverage']['0.95']['coverage']:.2f}  {s['verdict']}"
        )
    print(
        f"{summary['n_sims']} simulations ({summary['n_unconverged']} not converged, "
        f"{summary['n_failed']} failed)"
    )
    for f in ("validation.nc", "validation.png", "validation.md"):
        print(Path(args.out) / f)
    return 0
