"""Why a TOD of in-patch arcs keeps the exact series: crossings cut too finely are biased.

beaminfer's every-circle simulation writes only the arcs that cross the planet's patch
(``--patch-deg`` half-width, ``--step-arcmin`` steps): consecutive crossings lie a spin
period apart with a few dozen off-beam samples between them, fewer than
:data:`beaminfer.infer.noise_crossings.SCREEN`, so
:func:`~beaminfer.infer.noise_crossings.merge_unscreened` joins them into one block, too
long for blocks, and the sampler keeps the exact O(N) series. This script measures what
cutting them anyway would cost: the MAP + Laplace posterior of the crossings' likelihood
at each ``--cut SCREEN,NEAR,FAR`` (merge threshold, context samples) against the exact
series' on the same TOD (Jupiter I, elliptical, 1/f noise ``--f-knee``), as mean
shifts in sd and sd ratios, and the CPU time of each fit.

Run: python benchmarks/bench_crossings_screen.py [--patch-deg 3] [--cut 8,48,16 --cut 8,192,64]
(figures go to docs/noise.md, "Full-rate TODs", and docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main() -> None:
    from bench_every_circle import simulate

    from beaminfer.infer import noise_crossings
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.runtime import configure

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patch-deg", type=float, default=3.0)
    ap.add_argument("--step-arcmin", type=float, default=5.0)
    ap.add_argument("--f-knee", type=float, default=0.1)
    ap.add_argument("--cut", action="append", help="SCREEN,NEAR,FAR (repeatable)")
    args = ap.parse_args()
    cuts = [tuple(map(int, c.split(","))) for c in (args.cut or ["8,48,16", "8,192,64"])]
    configure()
    with tempfile.TemporaryDirectory() as tmp:
        tod = simulate(args, Path(tmp))  # the every-circle benchmark's TOD, smaller patch
        model = build_model([tod], "elliptical", noise="correlated")
        c0 = time.process_time()
        exact = fit_map(model, strict=False, likelihood="exact")
        record = {
            "machine": f"{platform.machine()} {os.cpu_count()} cores",
            "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
            "samples": int(model.transits[0].n),
            "params": [name for name, _ in model.layout()],
            "exact": {"cpu_s": time.process_time() - c0, "likelihood": exact["map_likelihood"]},
            "cuts": [],
        }
        sd = np.sqrt(np.diag(exact["_cov"]))
        default = noise_crossings.crossing_whiteners
        try:
            for screen, near, far in cuts:
                noise_crossings.crossing_whiteners = functools.partial(
                    default, screen=screen, near=near, far=far
                )
                c0 = time.process_time()
                fast = fit_map(model, strict=False)
                shift = (fast["_vec"] - exact["_vec"]) / sd
                ratio = np.sqrt(np.diag(fast["_cov"])) / sd
                record["cuts"].append(
                    {
                        "screen": screen,
                        "near": near,
                        "far": far,
                        "cpu_s": time.process_time() - c0,
                        "likelihood": fast["map_likelihood"],
                        "max_abs_mean_shift_sd": float(np.max(np.abs(shift))),
                        "mean_shift_sd": shift.round(3).tolist(),
                        "max_abs_sd_ratio_minus_1": float(np.max(np.abs(ratio - 1))),
                    }
                )
                print(json.dumps(record["cuts"][-1]), flush=True)
        finally:
            noise_crossings.crossing_whiteners = default
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
