"""``beaminfer budget``: the planet's brightness temperature with its full error budget."""

from __future__ import annotations

import argparse
from pathlib import Path

from beaminfer.cli.args import FRACTION, NONNEG, POS, SEED, count

#: Numeric options (name, type, help); defaults come from the library (budget DEFAULTS).
NUMBERS = (
    ("calibration", NONNEG, "1-sigma relative calibration error"),
    ("calibration_factor", POS, "central calibration correction, true/assumed scale"),
    (
        "sidelobe_fraction",
        FRACTION,
        "fraction of the beam power outside the main beam, f_sl (None: the data's, the "
        "simulated beam.sidelobe_fraction)",
    ),
    ("sidelobe_rel_error", NONNEG, "1-sigma relative error of f_sl"),
    ("radius_error_scale", NONNEG, "multiply the IAU planet-radius errors (0: off)"),
    ("distance_error_km", NONNEG, "1-sigma error of <d> (None: the ephemeris's figure)"),
    ("ring_frequency_ghz", POS, "frequency of Saturn's ring brightness model (GHz)"),
    ("n_mc", count(1, 10_000_000), "Monte Carlo draws"),
    ("seed", SEED, "Monte Carlo seed"),
)
RINGS = {"data": None, "yes": True, "no": False}
PRESET_CHOICES = {"paper": ("paper",), "planck": ("planck",), "all": ("paper", "planck")}


def add_parser(subparsers) -> None:
    """Register ``beaminfer budget``."""
    from beaminfer.products.budget import DEFAULTS, DISCS, SOURCES

    p = subparsers.add_parser(
        "budget",
        help="planet brightness temperature T_b with a full error budget",
        description="Push beam posteriors forward to T_b = c r_k <d>^2 Omega_main / "
        "((1 - f_sl) A), draw by draw with the calibration, the sidelobe fraction, the "
        "planet radii and the ephemeris distance, and tabulate each source's share of the "
        "variance of ln T_b. Writes budget.json, budget.csv and budget_shares.png. "
        "See docs/budget.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("posteriors", nargs="+", metavar="POSTERIOR.nc", help="ArviZ posterior files")
    for name, kind, text in NUMBERS:
        p.add_argument("--" + name.replace("_", "-"), type=kind, default=DEFAULTS[name], help=text)
    disc_help = "projected (seen from the spacecraft), pi R_eq R_pol, pi R_eq^2; None: as data"
    p.add_argument("--disc", choices=DISCS, default=DEFAULTS["disc"], help=disc_help)
    scope_help = "one calibration error for all, or one per radiometer shared by its transits"
    p.add_argument("--calibration-scope", choices=("channel", "radiometer"), help=scope_help)
    p.add_argument("--rings", choices=RINGS, default="data", help="Saturn's ring term")
    p.add_argument("--same-tb", action="store_true", help="also a combined T_b per planet")
    p.add_argument(
        "--exclude",
        nargs="+",
        default=[],
        metavar="SOURCE",
        choices=SOURCES,
        help="hold these sources at their central values (what-if budgets)",
    )
    p.add_argument(
        "--preset",
        choices=(*PRESET_CHOICES, "none"),
        default="all",
        help="reference T_b to compare with (all: the paper's and Planck-LFI's, Maris et al. 2021)",
    )
    out_help = "output folder (None: beside the first posterior)"
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help=out_help)
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run, out_folder=out_folder)


def out_folder(args: argparse.Namespace) -> Path:
    """The output folder: ``--out``, else the first posterior's folder."""
    return args.out if args.out is not None else Path(args.posteriors[0]).parent


def run(args: argparse.Namespace) -> int:
    """Run ``beaminfer budget``."""
    from beaminfer.products.budget import budget_command

    options = {name: getattr(args, name) for name, _, _ in NUMBERS}
    options.update(disc=args.disc, same_tb=args.same_tb, exclude=args.exclude)
    options.update(rings=RINGS[args.rings], calibration_scope=args.calibration_scope or "channel")
    options["presets"] = PRESET_CHOICES.get(args.preset, ())
    for path in budget_command(args.posteriors, args.out, force=args.force, **options):
        print(f"wrote {path}")
    return 0
