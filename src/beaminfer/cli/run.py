"""``beaminfer run``: simulate, fit, sample and budget a scenario; write an HTML report."""

from __future__ import annotations

import argparse

from beaminfer.cli.args import ORDER_CAP, SEED


def add_parser(sub) -> None:
    """Register ``beaminfer run``."""
    from beaminfer.beams import registry
    from beaminfer.cli.noise_options import add_noise_options
    from beaminfer.cli.sample import add_nuts_options

    p = sub.add_parser(
        "run",
        help="simulate, fit, sample and budget a scenario; write an HTML report",
        description="The main job: simulate the scenario's transit, fit it (MAP), sample the "
        "posterior (NUTS), derive T_b with its error budget and the beam window function B_l "
        "with its bands (lmax where the MAP beam's B_l^2 = 1e-4, rounded up to 100), run a "
        "posterior predictive check and write DIR/report.html (a single offline file with "
        "embedded figures) with the figures also as PNG files, and DIR/manifest.json listing "
        "every file, the step that made it and its SHA-256. Rerunning into the same DIR "
        "resumes: steps whose inputs and outputs match the manifest are skipped. See "
        "docs/report.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default=None,
        help="scenario TOML file (default: the package's paper_jupiter1_elliptical.toml)",
    )
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument(
        "--model",
        choices=registry.choices(auto=True),
        default="elliptical",
        metavar="MODEL",
        help="beam model: elliptical, circular, hermite3 ... hermite8, hermite3w ... hermite8w "
        "(with a free radial wing profile), or auto (fit "
        "elliptical, hermite3, ... up to --order-cap, stop after two orders without a PSIS-LOO "
        "gain of 2 dse, keep the richest LOO-equivalent model; the window is the envelope of "
        "the LOO-equivalent models' bands; every candidate's posterior and compare.csv/json "
        "are kept; see docs/beams.md)",
    )
    p.add_argument(
        "--order-cap",
        type=ORDER_CAP,
        default=registry.MAX_ORDER,
        help="auto: top order",
    )
    p.add_argument("--pointing", action="store_true", help="fit per-ring pointing offsets")
    p.add_argument("--smearing", action="store_true", help="model rotation smearing")
    add_noise_options(p)
    add_nuts_options(p, "sampler (and PPC) seed")
    p.add_argument(
        "--sim-seed", type=SEED, default=None, help="simulation seed (default: scenario's)"
    )
    p.add_argument("--force", action="store_true", help="redo every step")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``beaminfer run``."""
    from beaminfer.cli.sample import flag_errors
    from beaminfer.workflow.run import run_pipeline
    from beaminfer.workflow.settings import RunSettings

    with flag_errors():
        settings = RunSettings(
            scenario=args.scenario,
            model=args.model,
            pointing=args.pointing,
            smearing=args.smearing,
            chains=args.chains,
            draws=args.draws,
            warmup=args.warmup,
            seed=args.seed,
            sim_seed=args.sim_seed,
            noise=args.noise,
            order_cap=args.order_cap,
        )
        run_pipeline(settings, args.out, force=args.force, progress=not args.quiet)
    return 0
