"""The correlated-noise likelihood's cost (issue 15): ring-mode NUTS, every-circle MAP.

1. Ring mode, paper Jupiter I (elliptical) with 1/f noise (``--f-knee``, default 0.1 Hz):
   NUTS 4 x (500 + 1000) with the white and with the correlated likelihood, side by side
   in one process, each run twice with one program cache (the second run is the warm
   one: traced programs kept, no compilation); the ratio correlated / white of the warm
   wall times is printed. The correlated posterior is checked against the inputs
   (|mean - truth| / sd) and its R-hat, ESS and divergences are printed.
2. Every-circle mode, Jupiter I with the same 1/f noise (``--circle-patch-deg``, default
   the scenario's 4.15 deg; ``--circle-step-arcmin`` default 5): the model build (the
   O(N J^2) celerite factorisation) and the MAP fit (O(N J) per pass), timed apart
   (benchmarks/bench_every_circle.py times these with CPU time too, and NUTS).

Run: python benchmarks/bench_noise_likelihood.py [--f-knee 0.1] [--draws 1000 --warmup 500]
     [--circle-patch-deg 4.15] [--skip-ring] [--skip-circle]
(figures go to docs/benchmarks.md, section "Correlated-noise likelihood").
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def simulate(out, **overrides):
    from helpers import MODELS, simulate_one

    t0 = time.perf_counter()
    path = simulate_one(MODELS / "paper_jupiter1_elliptical.toml", out, **overrides)[0]
    return path, time.perf_counter() - t0


def ring_bench(args, tmp) -> dict:
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map, truth_vector
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.programs import ProgramCache
    from beaminfer.infer.sample import run_nuts, summarize, to_inference_data

    tod, t_sim = simulate(
        tmp / "ring", noise={"white_sigma_mk": 0.17, "f_knee_hz": args.f_knee, "slope": 1.0}
    )
    transits = load_transits([tod])
    out = {"f_knee_hz": args.f_knee, "simulate_s": t_sim}
    for noise in ("white", "correlated"):
        t = time.perf_counter()
        model = BeamModel("elliptical", transits, noise=noise)
        t_build = time.perf_counter() - t
        t = time.perf_counter()
        fit = fit_map(model, strict=False)
        t_map = time.perf_counter() - t
        cache = ProgramCache()
        walls = []
        for seed in (0, 1):
            t = time.perf_counter()
            res, info = run_nuts(
                model,
                chains=4,
                draws=args.draws,
                warmup=args.warmup,
                seed=seed,
                progress=False,
                map_result=fit,
                program_cache=cache,
            )
            walls.append(time.perf_counter() - t)
        idata = to_inference_data(model, res, info)
        df, diag = summarize(idata, quiet=True)
        post = idata.posterior
        truth = truth_vector(model)
        pulls = {}
        for k, (name, _) in enumerate(model.layout()):
            x = np.asarray(post[name]).reshape(-1)
            pulls[name] = float((x.mean() - truth[k]) / x.std())
        out[noise] = {
            "build_s": t_build,
            "map_s": t_map,
            "map_chi2_dof": fit["chi2_dof"],
            "nuts_first_s": walls[0],
            "nuts_warm_s": walls[1],
            "n_likelihood_samples": info["n_likelihood_samples"],
            "max_r_hat": diag["max_r_hat"],
            "min_ess_bulk": diag["min_ess_bulk"],
            "min_ess_tail": diag["min_ess_tail"],
            "divergences": diag["divergences"],
            "pulls_posterior_sd": pulls,
        }
        print(noise, json.dumps(out[noise], indent=1), flush=True)
    out["ratio_warm_correlated_over_white"] = (
        out["correlated"]["nuts_warm_s"] / out["white"]["nuts_warm_s"]
    )
    print(
        f"ring NUTS warm wall: correlated / white = {out['ratio_warm_correlated_over_white']:.2f}"
    )
    return out


def circle_bench(args, tmp) -> dict:
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer import noise_cov
    from beaminfer.infer.fit import fit_map, truth_vector
    from beaminfer.infer.models import BeamModel

    tod, t_sim = simulate(
        tmp / "circle",
        scanning={
            "sampling": "circle",
            "patch_half_width_deg": args.circle_patch_deg,
            "sample_step_arcmin": args.circle_step_arcmin,
        },
        noise={"white_sigma_mk": 0.17, "f_knee_hz": args.f_knee, "slope": 1.0},
    )
    transits = load_transits([tod])
    t = time.perf_counter()
    model = BeamModel("elliptical", transits, noise="correlated")
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    fit = fit_map(model, strict=False)
    t_map = time.perf_counter() - t
    t = time.perf_counter()
    fit2 = fit_map(model, strict=False)  # compiled: the fit alone
    t_map2 = time.perf_counter() - t
    pulls = (fit["_vec"] - truth_vector(model)) / np.sqrt(np.diag(fit["_cov"]))
    out = {
        "patch_half_width_deg": args.circle_patch_deg,
        "sample_step_arcmin": args.circle_step_arcmin,
        "n_samples": model.n_data,
        "ou_components_kept": noise_cov.series_components(model.arrays[0]),
        "simulate_s": t_sim,
        "build_factor_s": t_build,
        "map_first_s_including_compile": t_map,
        "map_again_s": t_map2,
        "map_evaluations": fit2["n_evaluations"],
        "chi2_dof": fit["chi2_dof"],
        "max_abs_pull": float(np.max(np.abs(pulls))),
    }
    print("every circle", json.dumps(out, indent=1), flush=True)
    return out


def main() -> None:
    from beaminfer.runtime import configure

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--f-knee", type=float, default=0.1)
    p.add_argument("--draws", type=int, default=1000)
    p.add_argument("--warmup", type=int, default=500)
    p.add_argument("--circle-patch-deg", type=float, default=4.15)
    p.add_argument("--circle-step-arcmin", type=float, default=5.0)
    p.add_argument("--skip-ring", action="store_true")
    p.add_argument("--skip-circle", action="store_true")
    args = p.parse_args()
    configure(compile_cache=False)
    result = {"machine": platform.platform(), "python": platform.python_version()}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not args.skip_ring:
            result["ring"] = ring_bench(args, tmp)
        if not args.skip_circle:
            result["circle"] = circle_bench(args, tmp)
    print(json.dumps(result, indent=1, default=float))


if __name__ == "__main__":
    main()
