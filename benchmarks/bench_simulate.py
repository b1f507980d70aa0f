"""Simulator speed and memory: one Jupiter transit (ring and every-circle modes) and a
whole one-year simulation of all four transits.

Each case runs in a fresh process and reports its wall time and its CPU time (all threads
of the process, ``time.process_time``): on a shared machine the wall time also counts the
waits for a core, the CPU time does not.

Run: python benchmarks/bench_simulate.py   (prints a table; figures go to docs/benchmarks.md)
"""

from __future__ import annotations

import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASE = r"""
import sys, time, resource, tempfile
from beaminfer.config.scenario import load, with_overrides
from beaminfer.runtime import configure
from beaminfer.simulate.run import simulate
configure()
sc = load(sys.argv[1])
mode = sys.argv[2]
if mode == "circle":
    sc = with_overrides(sc, scanning={"sampling": "circle"})
t = time.perf_counter()
c = time.process_time()
with tempfile.TemporaryDirectory() as d:
    paths = simulate(sc, d, force=True, progress=False)
    import xarray as xr
    n = sum(xr.open_dataset(p).sizes["sample"] for p in paths)
dt = time.perf_counter() - t
cpu = time.process_time() - c
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{n} {dt:.3f} {cpu:.3f} {rss:.0f}")
"""


def run_case(scenario: str, mode: str):
    out = subprocess.run(
        [sys.executable, "-c", CASE, str(ROOT / "models" / scenario), mode],
        capture_output=True,
        text=True,
        check=True,
    )
    n, dt, cpu, rss = out.stdout.split()
    return int(n), float(dt), float(cpu), float(rss)


def main() -> None:
    print(
        f"# {time.strftime('%Y-%m-%d %H:%M')} {platform.processor() or platform.machine()} "
        f"python {platform.python_version()}"
    )
    print(
        f"{'case':<44}{'samples':>10}{'wall s':>9}{'cpu s':>9}{'cpu/wall':>9}"
        f"{'Msamp/cpu s':>12}{'peak MB':>9}{'cpu vs 1st':>11}"
    )
    first = None
    for scenario, mode, label in (
        ("paper_jupiter1_elliptical.toml", "ring", "Jupiter I, ring-averaged (paper)"),
        ("paper_jupiter1_elliptical.toml", "circle", "Jupiter I, every spin circle (72 Hz)"),
        ("paper_elliptical.toml", "ring", "one year, all four transits, ring mode"),
        ("paper_elliptical.toml", "circle", "one year, all four transits, every circle"),
    ):
        n, dt, cpu, rss = run_case(scenario, mode)
        first = first or cpu
        print(
            f"{label:<44}{n:>10}{dt:>9.2f}{cpu:>9.2f}{cpu / dt:>9.2f}"
            f"{n / cpu / 1e6:>12.3f}{rss:>9.0f}{cpu / first:>10.2f}x"
        )


if __name__ == "__main__":
    main()
