"""Throughput and verdicts of an SBC ensemble of the paper's Jupiter I setup, batched and not.

Runs ``--n-sims`` simulations of models/paper_jupiter1_elliptical.toml (4.15 deg
patch, 0.17 mK, default priors) on a LocalCluster of ``--workers`` single-threaded
processes twice, side by side: unbatched (``batch=1``: one task, one MAP fit and one
NUTS run per simulation) and batched (blocks of ``--batch`` simulations per task, their
MAP fits in one vectorized program and their NUTS fits ``--nuts-batch`` per program;
default: the device decides, one at a time on a CPU). Each writes its report to
``--out``/unbatched and ``--out``/batched; prints simulations per minute (wall time of
the whole ensemble, cluster start and compilation included), their ratio and the
per-parameter verdicts as JSON. Run from the repository root:

    PYTHONPATH=src python benchmarks/bench_validate.py --n-sims 100 --workers 2 --out /tmp/sbc

``--modes batched`` runs one of them only; ``--workers 1 --threads-per-worker 2``
runs one worker process with two task threads that share its compiled programs. The
wall time includes compilation: NUTS
programs are compiled once per model structure and padded likelihood length and kept
in the user cache (~/.cache/beaminfer), keyed by the sources of the density, so the
first run after a change to those sources compiles them all (seconds each);
``--warm-up`` runs the batched ensemble once before measuring. The per-block timeline
(worker, start, end, CPU time, phases, programs added) is printed to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def run_mode(cfg, out, workers: int, batch: int, nuts_batch, threads: int = 1) -> dict:
    """One ensemble: its throughput and verdicts."""
    import resource

    from beaminfer.report.validation import write_report
    from beaminfer.workflow.validate.ensemble import run_ensemble

    def cpu_s() -> float:  # this process and its finished children (the cluster's processes)
        own, kids = (
            resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
        )
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    c0 = cpu_s()
    t0 = time.perf_counter()
    res = run_ensemble(
        cfg,
        Path(out),
        n_workers=workers,
        progress=True,
        force=True,
        batch=batch,
        nuts_batch=nuts_batch,
        threads_per_worker=threads,
    )
    wall = time.perf_counter() - t0
    cpu = cpu_s() - c0
    summary = write_report(cfg, res, out)
    if (Path(out) / "timeline.json").exists():
        print_timeline(Path(out) / "timeline.json")
    return {
        "batch": batch,
        "nuts_batch": nuts_batch if batch > 1 else 1,
        "wall_s": wall,
        "sims_per_minute": 60.0 * cfg.n_sims / wall,
        # CPU seconds of the whole run (client, scheduler, workers): what a busy machine
        # inflates least; 2 cores at 100 simulations per minute give 1.2 s per simulation
        "cpu_s": cpu,
        "cpu_s_per_sim": cpu / cfg.n_sims,
        "mean_s_per_sim_per_worker": summary["mean_wall_s_per_sim"],
        "load_avg_1min_at_end": os.getloadavg()[0],
        "n_unconverged": summary["n_unconverged"],
        "n_failed": summary["n_failed"],
        "pooled_chi2_p": summary["pooled_chi2"]["p_value"],
        "verdicts": {
            p: {
                "chi2_p": s["chi2"]["p_value"],
                "cov95": s["coverage"]["0.95"]["coverage"],
                "verdict": s["verdict"],
            }
            for p, s in summary["params"].items()
        },
    }


def print_timeline(path: Path) -> None:
    """One line per block (to stderr): worker, start/end/arrival (s since the run began),
    CPU time, phases and the programs it added; then per worker its first start and
    last end."""
    import sys

    tl = json.loads(path.read_text())
    say = lambda text: print(text, file=sys.stderr)  # noqa: E731
    marks = {k: round(v, 1) for k, v in tl.items() if k.endswith("_s") and k != "wall_s"}
    say(f"timeline {path}: {marks}")
    say("first size   pid  start    end arrive   cpu  setup   sim   map  nuts   rec  new")
    workers = {}
    for b in tl["blocks"]:
        say(
            f"{b['first']:5d} {b['size']:4d} {b['pid']:5d} {b['start_s']:6.1f} {b['end_s']:6.1f} "
            f"{b['arrived_s']:6.1f} {b['cpu_s']:5.1f} {b.get('setup_s', 0):6.1f} "
            + " ".join(f"{b.get(k, 0):5.1f}" for k in ("simulate_s", "map_s", "nuts_s", "record_s"))
            + f" {b['new_programs']:4d}"
        )
        w = workers.setdefault(b["pid"], [b["start_s"], b["end_s"], 0.0])
        w[0], w[1], w[2] = min(w[0], b["start_s"]), max(w[1], b["end_s"]), w[2] + b["cpu_s"]
    for pid, (first, last, cpu) in workers.items():
        say(f"worker {pid}: first block {first:.1f} s, last done {last:.1f} s, cpu {cpu:.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-sims", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--draws", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--batch", type=int, default=8, help="simulations per task (batched)")
    ap.add_argument("--nuts-batch", type=int, default=None, help="NUTS fits per program")
    ap.add_argument("--modes", default="unbatched,batched")
    ap.add_argument("--threads-per-worker", type=int, default=1, help="task threads per worker")
    ap.add_argument("--scenario", default="models/paper_jupiter1_elliptical.toml")
    ap.add_argument("--mode", default="sbc")
    ap.add_argument("--out", required=True)
    ap.add_argument(
        "--warm-up",
        action="store_true",
        help="first run the batched ensemble once, untimed (compiles the programs of the "
        "present sources into the user cache), then measure",
    )
    a = ap.parse_args()

    from beaminfer.config.scenario import load
    from beaminfer.products.calibration.config import EnsembleConfig
    from beaminfer.runtime import configure

    configure()
    cfg = EnsembleConfig(
        load(a.scenario).text,
        mode=a.mode,
        n_sims=a.n_sims,
        chains=a.chains,
        draws=a.draws,
        warmup=a.warmup,
    )
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_avg_1min_at_start": os.getloadavg()[0],
        "workers": a.workers,
        "threads_per_worker": a.threads_per_worker,
        "n_sims": a.n_sims,
    }
    if a.warm_up:
        t0 = time.perf_counter()
        run_mode(
            cfg, Path(a.out) / "warm-up", a.workers, a.batch, a.nuts_batch, a.threads_per_worker
        )
        out["warm_up_wall_s"] = time.perf_counter() - t0
    for mode in a.modes.split(","):
        batch = 1 if mode == "unbatched" else a.batch
        out[mode] = run_mode(
            cfg, Path(a.out) / mode, a.workers, batch, a.nuts_batch, a.threads_per_worker
        )
    if "unbatched" in out and "batched" in out:
        out["speedup_batched_over_unbatched"] = (
            out["batched"]["sims_per_minute"] / out["unbatched"]["sims_per_minute"]
        )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
