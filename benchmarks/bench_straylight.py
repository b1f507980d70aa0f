"""Benchmark and reference figures of the straylight simulation (paper Sect. 4).

A full year, one circle per hourly ring sampled every 5 arcmin, Sun + Earth +
Moon through the default parametric pattern, simple and precessing (10 deg,
6 months) scans at alpha = 80 deg. Prints the maximum and rms of the averaged
maps, samples/s and the peak RSS. Run from the repository root:

    PYTHONPATH=src python benchmarks/bench_straylight.py [--days 365.25] [--workers 2]

Each scan strategy runs in a fresh process so that the peak RSS is its own.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time


def one(days: float, precession_deg: float, workers: int, nside: int) -> dict:
    from beaminfer.studies.straylight.accumulate import simulate_straylight
    from beaminfer.studies.straylight.pattern import ParametricPattern
    from beaminfer.studies.straylight.scan_simple import SimpleScan

    pattern = ParametricPattern()
    scan = SimpleScan(duration_days=days, precession_deg=precession_deg)
    t0 = time.perf_counter()
    norm = pattern.integral_4pi()
    maps = simulate_straylight(pattern, scan, nside=nside, n_workers=workers, norm_sr=norm)
    wall = time.perf_counter() - t0
    s = maps.summary()
    return {
        "precession_deg": precession_deg,
        "n_rings": scan.n_rings,
        "samples_per_ring": scan.n_per_ring,
        "n_samples": maps.n_samples,
        "wall_s": wall,
        "samples_per_s": maps.n_samples / wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "observed_sky_fraction": s["observed_sky_fraction"],
        "max_uk": {k: v["max_k"] * 1e6 for k, v in s["maps"].items()},
        "rms_uk": {k: v["rms_k"] * 1e6 for k, v in s["maps"].items()},
        "tod_max_uk": {k: v["tod_max_k"] * 1e6 for k, v in s["maps"].items()},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=365.25)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nside", type=int, default=128)
    ap.add_argument("--child", type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(one(args.days, args.child, args.workers, args.nside)))
        return 0
    print(
        f"# {platform.node()} {platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M %Z')}"
    )
    for prec in (0.0, 10.0):
        cmd = [
            sys.executable,
            __file__,
            "--days",
            str(args.days),
            "--workers",
            str(args.workers),
            "--nside",
            str(args.nside),
            "--child",
            str(prec),
        ]
        r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        name = "precessing (10 deg, 6 months)" if prec else "simple"
        print(
            f"{name}: {r['n_samples']:.3e} samples ({r['n_rings']} rings x "
            f"{r['samples_per_ring']}), {r['wall_s']:.1f} s, "
            f"{r['samples_per_s'] / 1e6:.2f} M samples/s, peak RSS {r['peak_rss_mb']:.0f} MB, "
            f"sky {r['observed_sky_fraction']:.3f}"
        )
        for body in ("sun", "earth", "moon", "total"):
            print(
                f"  {body:6s} max {r['max_uk'][body]:.4f} uK  rms {r['rms_uk'][body]:.4f} uK"
                f"  (TOD max {r['tod_max_uk'][body]:.4f} uK)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
