"""One LiteBIRD-like detector end to end: its Jupiter passes, the MAP fit and NUTS.

The scenario ``models/litebird_jupiter.toml`` (one MFT-like detector, M1-140: 30.8'
FWHM, 31 Hz, white noise; two weeks of the precessing law). The script reports what the
issue asks of the science (the pass count and crossing angles, every beam parameter's
distance from the truth in posterior sd, psi included, chi2/DOF against its band) and
the per-detector cost (simulation, fit, NUTS; wall and CPU time, peak RSS), and writes
them as JSON. ``--detectors N`` projects N detectors on ``--cores`` cores from the
measured per-detector CPU time (docs/benchmarks.md).

Run: python benchmarks/bench_litebird.py [--out FILE.json] [--detectors 4508 --cores 100]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

TRUTH_KEYS = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")
STAGES = ("simulate", "fit", "nuts")


def _timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def main(argv=None) -> dict:
    from beaminfer.config.scenario import load
    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.sample import posterior_draws, run_nuts
    from beaminfer.runtime import configure
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import planet_transits, simulate_transit

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "models" / "litebird_jupiter.toml"))
    ap.add_argument("--out", default="")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--detectors", type=int, default=4508)
    ap.add_argument("--cores", type=int, default=100)
    args = ap.parse_args(argv)
    configure()
    sc = load(args.scenario)

    def sim(seed):
        geom = build_geometry(sc)
        found = planet_transits(sc, geom, "jupiter")
        return simulate_transit(sc, geom, "jupiter", 1, found[0], seed)

    def detector(seed):
        """One detector end to end; its products and (wall, cpu) per stage."""
        tod, *c_sim = _timed(lambda: sim(seed))
        model = BeamModel("elliptical", [load_transit(tod)], priors=sc.priors)
        fit, *c_fit = _timed(lambda: fit_map(model))
        (draws, _), *c_nuts = _timed(
            lambda: run_nuts(
                model,
                chains=args.chains,
                draws=args.draws,
                warmup=args.warmup,
                seed=seed,
                progress=False,
                map_result=fit,
            )
        )
        cost = {
            k: {"wall": c[0], "cpu": c[1]}
            for k, c in zip(STAGES, (c_sim, c_fit, c_nuts), strict=True)
        }
        return tod, model, fit, draws, cost

    # the first detector compiles the programs; the second (other noise) reuses them, as
    # every later detector of a campaign worker does
    tod, model, fit, draws, cold = detector(sc.seed)
    _, _, _, _, warm = detector(sc.seed + 1)
    a = tod.attrs
    post = posterior_draws(model, draws)
    truth = {k: float(getattr(sc.beam, k)) for k in TRUTH_KEYS}
    params = {}
    for k, v in truth.items():
        x = np.asarray(post[k]).ravel()
        mean, sd = float(np.mean(x)), float(np.std(x, ddof=1))
        params[k] = {
            "truth": v,
            "map": float(fit["params"][k]["value"]),
            "map_error": float(fit["params"][k]["error"]),
            "mean": mean,
            "sd": sd,
            "z": (mean - v) / sd,
        }
    rk = np.exp(np.asarray(post["log_r_k"])[..., 0]).ravel()
    params["r_k_mk"] = {
        "truth": float(a["true_r_k_mk"]),
        "mean": float(rk.mean()),
        "sd": float(rk.std(ddof=1)),
        "z": float((rk.mean() - a["true_r_k_mk"]) / rk.std(ddof=1)),
    }
    angles = np.asarray(a["crossing_angles_deg"], dtype=float)
    per_det_cpu = sum(c["cpu"] for c in warm.values())
    compile_cpu = sum(c["cpu"] for c in cold.values()) - per_det_cpu
    n, cores = args.detectors, args.cores
    rec = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}",
        "scenario": Path(args.scenario).name,
        "samples": int(tod.sizes["sample"]),
        "n_passes": int(a["n_passes"]),
        "crossing_angles_deg": {
            "min": float(angles.min()),
            "max": float(angles.max()),
            "spread": float(np.ptp(angles)),
            "all": [round(float(v), 2) for v in angles],
        },
        "params": params,
        "chi2_dof": float(fit["chi2_dof"]),
        "chi2_band": [float(v) for v in fit["chi2_band"]],
        "nuts": {"chains": args.chains, "draws": args.draws, "warmup": args.warmup},
        "cost_s": {"first_detector": cold, "next_detector": warm},
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "projection": {
            "detectors": n,
            "cores": cores,
            "cpu_s_per_detector": per_det_cpu,
            "compile_cpu_s_per_worker": compile_cpu,
            "wall_h": (math.ceil(n / cores) * per_det_cpu + compile_cpu) / 3600.0,
            "waves": math.ceil(n / cores),
            "note": "one single-threaded worker per core, ceil(N / cores) detectors each at the "
            "next detector's CPU time, plus one compilation per worker; no scheduler overhead",
        },
    }
    print(
        f"{rec['samples']} samples, {rec['n_passes']} passes, crossing angles "
        f"{angles.min():.1f} .. {angles.max():.1f} deg (spread {np.ptp(angles):.1f} deg)"
    )
    for k, p in params.items():
        print(
            f"  {k:13s} truth {p['truth']:.6g}  mean {p['mean']:.6g}  sd {p['sd']:.3g}  "
            f"z {p['z']:+.2f}"
        )
    lo, hi = rec["chi2_band"]
    print(f"  chi2/DOF {rec['chi2_dof']:.4f} in [{lo:.4f}, {hi:.4f}]")
    for which, costs in rec["cost_s"].items():
        for k, c in costs.items():
            print(f"  {which:14s} {k:9s} wall {c['wall']:7.2f} s  cpu {c['cpu']:7.2f} s")
    print(f"  peak RSS {rec['peak_rss_mib']:.0f} MiB")
    pr = rec["projection"]
    print(
        f"  projection: {n} detectors x {per_det_cpu:.1f} CPU-s (+ {compile_cpu:.1f} s compile "
        f"per worker) on {cores} cores = {pr['wall_h']:.2f} h"
    )
    if args.out:
        Path(args.out).write_text(json.dumps(rec, indent=1))
    return rec


if __name__ == "__main__":
    main()
