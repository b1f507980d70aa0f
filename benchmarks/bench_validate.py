"""Throughput and verdicts of an SBC ensemble of the paper's Jupiter I setup.

Runs ``--n-sims`` simulations of models/paper_jupiter1_elliptical.toml (4.15 deg
patch, 0.17 mK, default priors) on a LocalCluster of ``--workers`` single-threaded
processes, writes the report to ``--out`` and prints simulations per minute (wall
time of the whole ensemble, compile included) and the per-parameter verdicts as
JSON. Run from the repository root:

    PYTHONPATH=src python benchmarks/bench_validate.py --n-sims 10 --workers 2 --out /tmp/sbc
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-sims", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--draws", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--scenario", default="models/paper_jupiter1_elliptical.toml")
    ap.add_argument("--mode", default="sbc")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()

    from beaminfer.config.scenario import load
    from beaminfer.report.validation import write_report
    from beaminfer.runtime import configure
    from beaminfer.science.validate.config import EnsembleConfig
    from beaminfer.science.validate.ensemble import run_ensemble

    configure()
    cfg = EnsembleConfig(
        load(a.scenario).text,
        mode=a.mode,
        n_sims=a.n_sims,
        chains=a.chains,
        draws=a.draws,
        warmup=a.warmup,
    )
    t0 = time.perf_counter()
    res = run_ensemble(cfg, Path(a.out), n_workers=a.workers, progress=True, force=True)
    wall = time.perf_counter() - t0
    summary = write_report(cfg, res, a.out)
    print(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "cpus": os.cpu_count(),
                "load_avg_1min_at_end": os.getloadavg()[0],
                "workers": a.workers,
                "n_sims": a.n_sims,
                "wall_s": wall,
                "sims_per_minute": 60.0 * a.n_sims / wall,
                "mean_s_per_sim_per_worker": summary["mean_wall_s_per_sim"],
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
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
