"""Many small Cholesky factorisations with OpenBLAS's threads and on one thread.

The noise likelihoods factorise one dense block per ring (ring mode) or per crossing
(full rate), a few hundred rows each: :func:`beaminfer.runtime.single_threaded_blas`
runs those loops on one BLAS thread. This script times the same loop (``--blocks``
blocks of ``--rows`` rows: Cholesky factor, a solve against 40 columns, an inverse
triangle, as :func:`beaminfer.infer.noise_crossings.crossing_whiteners` does) both
ways, side by side, ``--repeats`` times alternating, and prints wall and CPU seconds,
their ratios and the load average.

Run: python benchmarks/bench_small_blas.py [--blocks 200] [--rows 170]
(figures go to docs/benchmarks.md, section "Small BLAS blocks").
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from threadpoolctl import threadpool_info, threadpool_limits

from beaminfer.runtime import single_threaded_blas


def blocks(n: int, rows: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` random well-conditioned SPD matrices of ``rows`` rows."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = rng.standard_normal((rows, rows))
        out.append(a @ a.T / rows + np.eye(rows))
    return out


def factorise(mats: list[np.ndarray]) -> float:
    """The loop: factor, solve 40 columns, invert a 40-row triangle; a checksum back."""
    total = 0.0
    for c in mats:
        f = cho_factor(c, lower=True)
        gain = cho_solve(f, c[:, :40])
        inv = solve_triangular(np.linalg.cholesky(c[:40, :40]), np.eye(40), lower=True)
        total += float(gain[0, 0] + inv[0, 0])
    return total


def timed(fn) -> dict:
    w, c = time.perf_counter(), time.process_time()
    fn()
    return {"wall_s": time.perf_counter() - w, "cpu_s": time.process_time() - c}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=200)
    ap.add_argument("--rows", type=int, default=170)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    mats = blocks(args.blocks, args.rows)
    runs = {"blas_threads": [], "one_thread": []}
    for _ in range(args.repeats):
        with threadpool_limits(limits=None):
            runs["blas_threads"].append(timed(lambda: factorise(mats)))
        with single_threaded_blas():
            runs["one_thread"].append(timed(lambda: factorise(mats)))
    best = {k: {q: min(r[q] for r in v) for q in ("wall_s", "cpu_s")} for k, v in runs.items()}
    record = {
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores",
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "load_average": os.getloadavg(),
        "blas": [
            (i["internal_api"], i.get("version"), i["num_threads"]) for i in threadpool_info()
        ],
        "blocks": args.blocks,
        "rows": args.rows,
        "best_of_repeats": best,
        "wall_ratio_threads_over_one": best["blas_threads"]["wall_s"]
        / best["one_thread"]["wall_s"],
        "cpu_ratio_threads_over_one": best["blas_threads"]["cpu_s"] / best["one_thread"]["cpu_s"],
    }
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
