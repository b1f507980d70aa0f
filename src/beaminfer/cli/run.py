"""``beaminfer run`` (simulate, fit, sample, budget, report) and ``beaminfer report``."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    from beaminfer.workflow.pipeline import DEFAULT_SCENARIO

    p = sub.add_parser(
        "run",
        help="simulate, fit, sample and budget a scenario; write an HTML report",
        description="The main job: simulate the scenario's transit, fit it (MAP), sample the "
        "posterior (NUTS), derive T_b with its error budget, run a posterior predictive check "
        "and write DIR/report.html (a single offline file with embedded figures) with the "
        "figures also as PNG files, and DIR/manifest.json listing every file, the step that "
        "made it and its SHA-256. Rerunning into the same DIR resumes: steps whose inputs and "
        "outputs match the manifest are skipped. See docs/report.md.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO), help="scenario TOML file")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument(
        "--model", choices=("elliptical", "circular"), default="elliptical", help="beam model"
    )
    p.add_argument("--pointing", action="store_true", help="fit per-ring pointing offsets")
    p.add_argument("--smearing", action="store_true", help="model rotation smearing")
    p.add_argument("--chains", type=int, default=4, help="NUTS chains (vectorized)")
    p.add_argument("--draws", type=int, default=1000, help="draws per chain")
    p.add_argument("--warmup", type=int, default=500, help="warmup iterations per chain")
    p.add_argument("--seed", type=int, default=0, help="sampler (and PPC) seed")
    p.add_argument(
        "--sim-seed", type=int, default=None, help="simulation seed (default: the scenario's)"
    )
    p.add_argument("--force", action="store_true", help="redo every step")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)

    r = sub.add_parser(
        "report",
        help="rebuild report.html and its PNG figures from a run directory",
        description="Rebuild DIR/report.html and the PNG figures from the products of a "
        "beaminfer run directory (fit, posterior, summary, Fisher, PPC, budget JSON) and "
        "update DIR/manifest.json.",
    )
    r.add_argument("dir", help="run directory written by beaminfer run")
    r.set_defaults(func=run_report)


def run(args) -> int:
    from pathlib import Path

    from beaminfer.errors import ScenarioError
    from beaminfer.workflow.pipeline import RunSettings, run_pipeline

    if not Path(args.scenario).is_file():
        raise ScenarioError(f"scenario file not found: {args.scenario}")
    if args.sim_seed is not None and args.sim_seed < 0:
        raise ScenarioError(f"--sim-seed must be >= 0, got {args.sim_seed}")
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
    )
    run_pipeline(settings, args.out, force=args.force, progress=not args.quiet)
    return 0


def run_report(args) -> int:
    import json
    from pathlib import Path

    from beaminfer.errors import BeamInferError
    from beaminfer.report.html import build_report
    from beaminfer.workflow.pipeline import MANIFEST, RunDir

    d = Path(args.dir)
    if not (d / MANIFEST).is_file():
        raise BeamInferError(f"{d}: no {MANIFEST}; not a beaminfer run directory")
    rd = RunDir(d, force=False)
    try:
        inputs = [p for s in ("simulate", "sample", "budget", "ppc") for p in rd.outputs(s)]
        outs = build_report(d, manifest=rd.manifest)
    except (KeyError, json.JSONDecodeError) as exc:
        raise BeamInferError(f"{d}: incomplete run directory ({exc})") from exc
    rd.record("report", {}, inputs, outs, 0.0)
    rd.write_manifest()
    print(d / "report.html")
    return 0
