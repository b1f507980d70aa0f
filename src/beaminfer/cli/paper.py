"""``beaminfer paper``: the paper's Tables 1 and 2 beside beaminfer's own values."""

from __future__ import annotations

import sys


def add_parser(sub) -> None:
    """Register ``beaminfer paper``."""
    p = sub.add_parser(
        "paper",
        help="the paper's Tables 1-2 beside beaminfer's values (HTML and CSV)",
        description="Simulate the paper scenarios of MODELS, MAP-fit every row of Table 2 "
        "the package can produce (no NUTS) and write DIR/paper.html, paper.csv and "
        "paper.json: the paper's values, ours, the difference in combined sd, and a note "
        "beside each row that differs (docs/paper.md).",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--models", default="models", help="folder of the paper scenarios (default: models)"
    )
    p.add_argument(
        "--quick", action="store_true", help="Table 1 and the Jupiter I elliptical row only"
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``beaminfer paper``."""
    from beaminfer.workflow.paper.run import paper_products

    def progress(line: str) -> None:
        print(f"beaminfer paper: {line}", file=sys.stderr, flush=True)

    paths = paper_products(
        args.out, args.models, quick=args.quick, force=args.force, progress=progress
    )
    for path in paths:
        print(path)
    return 0
