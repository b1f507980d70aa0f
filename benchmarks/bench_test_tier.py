"""The fast tier's cost, test files against their version at another commit, side by side.

Issue 27: the fast tier (``python -m pytest -m "not slow" -n 2``) should run in under
3 minutes on 2 cores. On a shared machine a whole-tier timing says more about the others'
load than about the tests, so this runs the given test files twice, one after the other:
as they are at ``--against`` (default ``main``) and as they are in the working tree, each
in a temporary copy of the repository (``src``, ``models`` and the rest linked, ``tests``
copied), with ``-p no:xdist -m "not slow"``, and prints for each the tests run, the wall
time and the CPU time (user + sys of pytest and every process it started: the figure the
others' load does not inflate much), and the ratio.

Run: python benchmarks/bench_test_tier.py [--against main] tests/cli/test_x.py ...
(figures go to docs/benchmarks.md)
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINKED = ("src", "models", "benchmarks", "docs", "examples", "scripts", "pyproject.toml")


def tree(rev: str | None, files: list[str], into: Path) -> Path:
    """A copy of the repository in ``into``: ``tests`` copied (``files`` as at ``rev``)."""
    for name in LINKED:
        if (ROOT / name).exists():
            (into / name).symlink_to(ROOT / name)
    shutil.copytree(ROOT / "tests", into / "tests", ignore=shutil.ignore_patterns("__pycache__"))
    for f in files if rev else ():
        text = subprocess.run(
            ["git", "show", f"{rev}:{f}"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
        (into / f).write_text(text)
    return into


def run(root: Path, files: list[str]) -> dict:
    """pytest on ``files`` in ``root``: tests passed, wall and CPU seconds."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-m", "not slow", *files]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=root, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    tail = res.stdout.strip().splitlines()[-1] if res.stdout.strip() else res.stderr[-500:]
    counts = {k: int(n) for n, k in re.findall(r"(\d+) (passed|failed|error)", tail)}
    return {
        "passed": counts.get("passed", 0),
        "failed": counts.get("failed", 0),
        "wall_s": wall,
        "cpu_s": cpu,
    }


def main(argv=None) -> None:
    """Print the two rows and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="test files, relative to the repository")
    ap.add_argument("--against", default="main", help="the commit to compare with")
    args = ap.parse_args(argv)
    rows = {}
    for label, rev in ((args.against, args.against), ("working tree", None)):
        with tempfile.TemporaryDirectory(prefix="tier-") as tmp:
            rows[label] = run(tree(rev, args.files, Path(tmp)), args.files)
    print(
        f"# {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
        f"python {platform.python_version()}; files: {' '.join(args.files)}"
    )
    for label, r in rows.items():
        print(
            f"{label:<14} {r['passed']:4d} passed {r['failed']:2d} failed  "
            f"wall {r['wall_s']:7.1f} s  CPU {r['cpu_s']:7.1f} s"
        )
    a, b = rows[args.against], rows["working tree"]
    print(f"ratio (working tree / {args.against}): CPU {b['cpu_s'] / a['cpu_s']:.2f}")


if __name__ == "__main__":
    main()
