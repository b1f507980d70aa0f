"""The noise-model options shared by ``fit``, ``sample``, ``run`` and ``validate``."""

from __future__ import annotations

from beaminfer.cli.args import NONNEG


def add_noise_options(p, estimates: bool = False) -> None:
    """Add ``--noise`` (and, for fit/sample, ``--noise-estimate``, ``--noise-offsets``)."""
    p.add_argument(
        "--noise",
        choices=("auto", "white", "correlated"),
        default="auto",
        help="noise model of the likelihood; auto: correlated (white + 1/f, docs/noise.md) "
        "where the TOD or its noise estimate has f_knee > 0, else white",
    )
    if estimates:
        p.add_argument(
            "--noise-estimate",
            nargs="+",
            metavar="FILE",
            help="`beaminfer noise` files, one per TOD (default: noise_<stem>.json beside "
            "each TOD if present, else the TOD's recorded noise)",
        )
        p.add_argument(
            "--noise-offsets",
            type=NONNEG,
            default=0.0,
            metavar="SD_MK",
            help="correlated ring mode: marginalise a per-ring baseline offset of this prior sd",
        )


def noise_kwargs(args) -> dict:
    """The noise settings of parsed fit/sample arguments, as the library takes them."""
    return {
        "noise": args.noise,
        "noise_estimate": args.noise_estimate,
        "noise_offset_sd_mk": args.noise_offsets,
    }
