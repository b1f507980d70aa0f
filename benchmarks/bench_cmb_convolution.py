"""Time the Sect. 3.3 study: sky alm + three beam alm + three total convolutions.

Three 30 GHz scan circles (alpha = 80 deg, 5' sampling: 12762 samples), the
Table 2 circular and elliptical fits and the stand-in realistic beam, at the
default lmax = 1200, mmax = 8, on ``--nthreads`` threads (the issue's target:
under 60 s on 2 cores, preparation included).

    PYTHONPATH=src python benchmarks/bench_cmb_convolution.py [--lmax 1200] [--mmax 8]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import ducc0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lmax", type=int, default=1200)
    ap.add_argument("--mmax", type=int, default=8)
    ap.add_argument("--nthreads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    t_import = time.perf_counter()
    from beaminfer.studies.cmb.scan import scan_circles
    from beaminfer.studies.cmb.spectrum import load_cl
    from beaminfer.studies.cmb.study import default_beams, run_study

    t_import = time.perf_counter() - t_import
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs visible")
    print(f"ducc0 {ducc0.__version__}, lmax={args.lmax}, mmax={args.mmax}, threads={args.nthreads}")
    print(f"load average before: {os.getloadavg()[0]:.2f}; import {t_import:.2f} s")
    best = None
    for i in range(args.repeat):
        t0 = time.perf_counter()
        cl = load_cl()
        samples = scan_circles()
        res = run_study(
            cl,
            samples,
            default_beams(),
            lmax=args.lmax,
            mmax=args.mmax,
            seed=1234,
            nthreads=args.nthreads,
        )
        wall = time.perf_counter() - t0
        best = wall if best is None else min(best, wall)
        parts = ", ".join(f"{k} {v:.2f}" for k, v in res.timings_s.items() if k != "total")
        print(f"run {i + 1}: {wall:.2f} s for {samples.n_samples} samples x 3 beams ({parts})")
    print(
        f"best: {best:.2f} s; rms: " + ", ".join(f"{k} {v:.3f} uK" for k, v in res.rms_uk.items())
    )


if __name__ == "__main__":
    main()
