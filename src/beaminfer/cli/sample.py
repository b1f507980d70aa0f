"""``beaminfer sample``: NUTS posterior of a beam model, ArviZ summary and Fisher bounds."""

from __future__ import annotations

import argparse
import contextlib

from beaminfer.cli.args import COUNT, COUNT0, SEED
from beaminfer.cli.fit import add_common, out_dir
from beaminfer.cli.noise_options import noise_kwargs
from beaminfer.constants import NUTS_CHAINS, NUTS_DRAWS, NUTS_WARMUP


def add_nuts_options(p, seed_help: str) -> None:
    """Add ``--chains``, ``--draws``, ``--warmup``, ``--seed`` (the library's defaults)."""
    p.add_argument("--chains", type=COUNT, default=NUTS_CHAINS, help="NUTS chains")
    p.add_argument("--draws", type=COUNT, default=NUTS_DRAWS, help="draws per chain")
    p.add_argument("--warmup", type=COUNT0, default=NUTS_WARMUP, help="warmup iterations per chain")
    p.add_argument("--seed", type=SEED, default=0, help=seed_help)


@contextlib.contextmanager
def flag_errors():
    """Re-raise a library SettingError naming the command-line flag instead."""
    from beaminfer.errors import BeamInferError
    from beaminfer.workflow.settings import SettingError

    try:
        yield
    except SettingError as exc:
        raise BeamInferError(exc.message("--" + exc.setting.replace("_", "-"))) from exc


def add_parser(sub) -> None:
    """Register ``beaminfer sample``."""
    p = sub.add_parser(
        "sample",
        help="NUTS posterior of a beam model (ArviZ netCDF) with a summary",
        description="Sample the posterior of the beam model with NumPyro's NUTS, starting "
        "from the MAP fit. Writes posterior_<model>.nc (ArviZ InferenceData: posterior, "
        "sample_stats, observed_data, log_likelihood per ring), summary_<model>.csv/.json "
        "(mean, sd, 94% HDI, R-hat, ESS bulk/tail, divergences), fit_<model>.json, "
        "fisher_<model>.json (Cramer-Rao bounds for the same data and model) and "
        "map_model_<model>.nc (the data and the model at the MAP, for the report).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_common(p)
    add_nuts_options(p, "sampler seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run, out_folder=out_dir)


def run(args) -> int:
    """Run ``beaminfer sample``."""
    from beaminfer.workflow.sample import sample_products

    with flag_errors():
        paths = sample_products(
            args.tods,
            args.model,
            out_dir(args),
            pointing=args.pointing,
            smearing=args.smearing,
            scenario=args.scenario,
            chains=args.chains,
            draws=args.draws,
            warmup=args.warmup,
            seed=args.seed,
            progress=not args.quiet,
            force=args.force,
            **noise_kwargs(args),
        )
    for path in paths.values():
        print(path)
    return 0
