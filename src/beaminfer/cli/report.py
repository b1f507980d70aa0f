"""``beaminfer report``: rebuild a run directory's report from its products."""

from __future__ import annotations


def add_parser(sub) -> None:
    """Register ``beaminfer report``."""
    r = sub.add_parser(
        "report",
        help="rebuild report.html and its PNG figures from a run directory",
        description="Rebuild DIR/report.html and the PNG figures from the products of a "
        "beaminfer run directory (fit, posterior, summary, Fisher, MAP model, PPC, budget, "
        "window) "
        "and update DIR/manifest.json.",
    )
    r.add_argument("dir", help="run directory written by beaminfer run")
    # the report reads products only: no JAX to switch to float64 (which would load it)
    r.set_defaults(func=run, out_folder=lambda args: args.dir, uses_jax=False)


def run(args) -> int:
    """Run ``beaminfer report``."""
    from beaminfer.workflow.run import rebuild_report

    print(rebuild_report(args.dir))
    return 0
