"""What an import costs: the third-party packages, ``import beaminfer.cli`` and ``--help``.

Issue 27: imports go at the top of modules, except the heavy optional ones, which stay in
the functions that need them (``tests/test_code_quality.py``, ``HEAVY``). This measures
which packages are heavy: each ``import X`` in a fresh interpreter, its CPU time
(user + sys of the child, the figure that does not depend on the others' load on a
shared machine) and wall time, less an empty interpreter's, the best of ``--repeat``
runs. Then the command line's own start: ``import beaminfer.cli`` and
``beaminfer --help`` (``python -m beaminfer --help``), with the heavy packages each
loaded (none may be).

Run: python benchmarks/bench_import_cost.py [--repeat 5] [--packages numpy jax ...]
[--src OTHER/src]
(figures go to docs/benchmarks.md)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the third-party packages beaminfer imports, cheapest first (roughly)
PACKAGES = (
    "tqdm",
    "ducc0",
    "numpy",
    "scipy",
    "scipy.optimize",
    "scipy.stats",
    "h5py",
    "celerite2",
    "astropy.units",
    "astropy.time",
    "astropy.coordinates",
    "dask",
    "matplotlib",
    "xarray",
    "distributed",
    "healpy",
    "jax",
    "numpyro",
    "arviz",
    "corner",
)

#: what ``--help`` must not load (the frameworks of tests/test_code_quality.py's HEAVY)
WATCH = ("jax", "numpyro", "dask", "distributed", "matplotlib", "arviz", "corner", "healpy")


SRC = [ROOT / "src"]


def run(code: str) -> tuple[float, float, str]:
    """CPU seconds (user + sys) and wall seconds of ``python -c code``, and its stdout."""
    env = {**os.environ, "PYTHONPATH": str(SRC[0]), "MPLBACKEND": "Agg"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode not in (0,):
        raise SystemExit(f"python -c {code!r} failed:\n{res.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, res.stdout


def best(code: str, repeat: int) -> tuple[float, float, str]:
    """The least CPU and the least wall time of ``repeat`` runs, and the last stdout."""
    runs = [run(code) for _ in range(repeat)]
    return min(r[0] for r in runs), min(r[1] for r in runs), runs[-1][2]


def loaded(statement: str) -> str:
    """Code running ``statement``, then printing the watched packages it loaded."""
    return f"import sys\n{statement}\nprint(sorted(m for m in {WATCH!r} if m in sys.modules))\n"


def main(argv=None) -> None:
    """Print the table (and ``--json`` the records)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--packages", nargs="*", default=list(PACKAGES))
    ap.add_argument("--json", action="store_true", help="one JSON line per row")
    ap.add_argument(
        "--src",
        type=Path,
        help="another source tree to import beaminfer from (say, `git archive REV src` "
        "unpacked), for a before/after",
    )
    args = ap.parse_args(argv)
    if args.src:
        SRC[0] = args.src.resolve()

    cpu0, wall0, _ = best("pass", args.repeat)
    rows = []
    for name in args.packages:
        cpu, wall, _ = best(f"import {name}", args.repeat)
        rows.append({"import": name, "cpu_s": cpu - cpu0, "wall_s": wall - wall0})
    help_code = (
        "from beaminfer.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    )
    for label, stmt in (("beaminfer.cli", "import beaminfer.cli"), ("beaminfer --help", help_code)):
        cpu, wall, out = best(loaded(stmt), args.repeat)
        heavy = out.strip().splitlines()[-1]
        rows.append({"import": label, "cpu_s": cpu - cpu0, "wall_s": wall - wall0, "heavy": heavy})

    print(
        f"# {platform.node()} {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
        f"python {platform.python_version()}, "
        f"best of {args.repeat}, less an empty interpreter ({cpu0:.3f} s CPU)"
    )
    print(f"{'import':<24} {'CPU s':>7} {'wall s':>7}  heavy loaded")
    for r in rows:
        print(f"{r['import']:<24} {r['cpu_s']:7.3f} {r['wall_s']:7.3f}  {r.get('heavy', '')}")
        if args.json:
            print(json.dumps(r))


if __name__ == "__main__":
    main()
