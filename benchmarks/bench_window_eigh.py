"""The window's covariance eigenmodes with OpenBLAS's threads and on one thread.

:func:`beaminfer.products.window.compute.eigenmodes` runs scipy's ``eigh`` on the
(lmax + 1)^2 covariance of the B_l draws. The window tests' posteriors are a circular
Gaussian beam, so that covariance has rank of a few. This script builds the same matrix
(``--draws`` draws of exp(-l (l + 1) sigma^2 / 2), sigma ~ N(20', 0.05'), lmax
``--lmax``) and times ``eigenmodes`` both ways, alternating, ``--repeats`` times, while
``--busy`` other processes spin on the CPU (1: the other pytest-xdist worker of ``-n 2`` on
2 cores). It prints the CPU seconds of each call, their ratio and the load average. On a
busy machine the threaded calls spin (issue 27; tests/conftest.py runs the suite on one
BLAS thread).

Run: python benchmarks/bench_window_eigh.py [--draws 200] [--lmax 520] [--repeats 5] [--busy 1]
(figures go to docs/benchmarks.md, section "Second round").
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.products.window.compute import eigenmodes, window_covariance


def cpu_s(cov: np.ndarray) -> float:
    """CPU seconds of one ``eigenmodes`` call (5 modes, as the window's default)."""
    t0 = time.process_time()
    eigenmodes(np.empty((2, cov.shape[0])), 5, cov)
    return time.process_time() - t0


def _spin() -> None:
    """Keep one core busy until terminated."""
    while True:
        pass


def main(argv=None) -> None:
    """Print the CPU seconds per call, threaded and on one thread, and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--lmax", type=int, default=520)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--busy", type=int, default=1, help="processes spinning meanwhile")
    args = ap.parse_args(argv)
    sig = np.random.default_rng(1).normal(20.0, 0.05, args.draws) * RAD_PER_ARCMIN
    ell = np.arange(args.lmax + 1)
    cov = window_covariance(np.exp(-np.outer(sig**2, ell * (ell + 1)) / 2))
    threads = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    rows = {"threaded": [], "one thread": []}
    busy = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(args.busy)]
    for p in busy:
        p.start()
    try:
        for _ in range(args.repeats):
            rows["threaded"].append(cpu_s(cov))
            with threadpool_limits(limits=1, user_api="blas"):
                rows["one thread"].append(cpu_s(cov))
    finally:
        for p in busy:
            p.terminate()
            p.join()
    print(
        f"# {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
        f"BLAS threads {threads}; {args.draws} draws, lmax {args.lmax}, {args.busy} busy"
    )
    for label, xs in rows.items():
        print(f"{label:<11} CPU s per call: {' '.join(f'{x:.3f}' for x in xs)}")
    a, b = np.median(rows["threaded"]), np.median(rows["one thread"])
    print(f"median ratio threaded / one thread: {a / b:.1f}")


if __name__ == "__main__":
    main()
