"""``beaminfer sample``: NUTS posterior of a beam model, ArviZ summary and Fisher bounds."""

from __future__ import annotations

import argparse

from beaminfer.cli.fit import add_common, out_dir, output_stem


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sample",
        help="NUTS posterior of a beam model (ArviZ netCDF) with a summary",
        description="Sample the posterior of the beam model with NumPyro's NUTS, starting "
        "from the MAP fit. Writes posterior_<model>.nc (ArviZ InferenceData: posterior, "
        "sample_stats, observed_data, log_likelihood per ring), summary_<model>.csv/.json "
        "(mean, sd, 94%% HDI, R-hat, ESS bulk/tail, divergences), fit_<model>.json and "
        "fisher_<model>.json (Cramer-Rao bounds for the same data and model).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_common(p)
    p.add_argument("--chains", type=int, default=4, help="number of chains (vectorized)")
    p.add_argument("--draws", type=int, default=1000, help="draws per chain")
    p.add_argument("--warmup", type=int, default=500, help="warmup iterations per chain")
    p.add_argument("--seed", type=int, default=0, help="sampler seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from beaminfer.workflow.pipeline import sample_products

    paths = sample_products(
        args.tods,
        args.model,
        out_dir(args),
        stem=output_stem(args),
        pointing=args.pointing,
        smearing=args.smearing,
        scenario=args.scenario,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        seed=args.seed,
        progress=not args.quiet,
        force=args.force,
    )
    for key in ("posterior", "summary", "fit", "fisher", "summary_json"):
        print(paths[key])
    return 0
