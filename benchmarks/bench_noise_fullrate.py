"""Full-rate 1/f noise (issue 29): the noise estimate and the correlated vs white MAP.

A continuous-scan Jupiter transit from the independent spectral synthesis of
tests/psd_synthesis.py (32.5 Hz, one circle a minute, ``--circles`` 820: 1.60 M samples,
1/f noise with ``--f-knee`` 0.1 Hz, slope 1, white 2 mK) is built in memory, then

1. the noise estimate of ``beaminfer noise`` (Welch periodogram of the off-beam,
   unflagged runs + Whittle fits, :func:`beaminfer.products.noise.estimate_dataset`),
   timed, with its f_knee against the input;
2. the white and the correlated model (the correlated one from that estimate; its build
   is the O(N) celerite factorisation), each MAP-fitted twice in one process (the
   second fit is the warm one: compiled programs kept); the correlated MAP runs on the
   crossings' likelihood (:mod:`beaminfer.infer.noise_crossings`) and, for reference,
   on the exact O(N) series; the ratios correlated / white are printed, and the
   crossings' MAP and errors against the exact series' (|d mean| / sd, sd ratio);
3. with ``--nuts``: NUTS ``--chains`` x (``--warmup`` + ``--draws``) with both
   likelihoods, twice each with one program cache (the second run warm), side by side;
   R-hat and ESS from the draws, steps per draw, the time of the sampler's likelihood
   arrays (``whiten``: the crossings' conditioning) and the CPU cost of one gradient
   (the per-ring log-likelihood that ``sample`` adds for LOO is left out: at the full
   rate it costs one O(N) series pass per draw).

Run: OPENBLAS_NUM_THREADS=1 python benchmarks/bench_noise_fullrate.py [--circles 820]
     [--f-knee 0.1] [--nuts] [--chains 4 --warmup 500 --draws 1000]
(one BLAS thread: on a loaded 2-core machine OpenBLAS's two threads slow the crossings'
small dense solves many-fold; the setting is recorded in the output).
(figures go to docs/benchmarks.md, section "Full-rate 1/f noise").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def timed(fn, *args, **kwargs):
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def main() -> None:
    from psd_synthesis import TRUTH, continuous_transit

    from beaminfer.infer.fit import fit_map, truth_vector
    from beaminfer.infer.products import build_model
    from beaminfer.products.noise import estimate_dataset
    from beaminfer.runtime import configure

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--circles", type=int, default=820)
    p.add_argument("--f-knee", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--nuts", action="store_true")
    p.add_argument("--chains", type=int, default=4)
    p.add_argument("--warmup", type=int, default=500)
    p.add_argument("--draws", type=int, default=1000)
    args = p.parse_args()
    configure(compile_cache=False)
    out = {
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "load_average_1m": os.getloadavg()[0],
        "python": platform.python_version(),
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    }
    ds, out["synthesis_s"] = timed(
        continuous_transit, args.seed, f_knee_hz=args.f_knee, n_circles=args.circles
    )
    out["n_samples"] = int(ds.sizes["sample"])
    radius = math.radians(6 * TRUTH["sigma_arcmin"] * math.sqrt(TRUTH["r"]) / 60.0)
    (data, est), out["noise_estimate_s"] = timed(estimate_dataset, ds, radius)
    out["noise_estimate"] = {
        "sigma_mk": est.sigma_mk,
        "f_knee_hz": est.f_knee_hz,
        "f_knee_err_hz": est.f_knee_err_hz,
        "slope": est.slope,
        "slope_err": est.slope_err,
        "f_knee_rel_err": est.f_knee_hz / args.f_knee - 1,
        "chunks": data.n_chunks,
        "chunk_samples": data.chunk_samples,
    }
    print(json.dumps(out, indent=1), flush=True)
    doc = {"estimate": dataclasses.asdict(est), "selection": data.selection()}
    white, out["white_build_s"] = timed(build_model, [ds], "elliptical", noise="white")
    corr, out["correlated_build_s"] = timed(
        build_model, [ds], "elliptical", noise="correlated", noise_estimates=[("bench", doc)]
    )
    fits = {}
    for name, model, kw in (
        ("white", white, {}),
        ("correlated", corr, {}),
        ("correlated_exact", corr, {"likelihood": "exact"}),
    ):
        first, t1 = timed(fit_map, model, strict=False, **kw)
        c = time.process_time()
        fit, t2 = timed(fit_map, model, strict=False, **kw)
        cpu_warm = time.process_time() - c
        fits[name] = fit
        sd = np.sqrt(np.diag(fit["_cov"]))
        out[name] = {
            "map_first_s": t1,
            "map_warm_s": t2,
            "map_warm_cpu_s": cpu_warm,
            "evaluations": fit["n_evaluations"],
            "chi2_dof": fit["chi2_dof"],
            "chi2_outside_band": fit["chi2_outside_band"],
            "max_abs_pull": float(np.max(np.abs((fit["_vec"] - truth_vector(model)) / sd))),
            "map_likelihood": fit["map_likelihood"],
        }
        print(name, json.dumps(out[name], indent=1), flush=True)
    sd = np.sqrt(np.diag(fits["correlated_exact"]["_cov"]))
    out["crossings_vs_exact"] = {
        "max_abs_dmean_over_sd": float(
            np.max(np.abs(fits["correlated"]["_vec"] - fits["correlated_exact"]["_vec"]) / sd)
        ),
        "max_abs_sd_ratio_minus_1": float(
            np.max(np.abs(np.sqrt(np.diag(fits["correlated"]["_cov"])) / sd - 1))
        ),
    }
    out["ratio_map_warm_cpu_correlated_over_white"] = (
        out["correlated"]["map_warm_cpu_s"] / out["white"]["map_warm_cpu_s"]
    )
    for k in ("first", "warm"):
        out[f"ratio_map_{k}_correlated_over_white"] = (
            out["correlated"][f"map_{k}_s"] / out["white"][f"map_{k}_s"]
        )
        out[f"ratio_map_{k}_exact_over_white"] = (
            out["correlated_exact"][f"map_{k}_s"] / out["white"][f"map_{k}_s"]
        )
    if args.nuts:
        out["nuts"] = nuts(args, {"white": white, "correlated": corr}, fits)
    print(json.dumps(out, indent=1, default=float))


def nuts(args, models, fits) -> dict:
    import arviz as az

    from beaminfer.infer.programs import ProgramCache
    from beaminfer.infer.sample import posterior_draws, run_nuts

    res = {}
    for name, model in models.items():
        cache = ProgramCache()
        walls, cpus = [], []
        for seed in (0, 1):
            t, c = time.perf_counter(), time.process_time()
            mcmc, info = run_nuts(
                model,
                chains=args.chains,
                draws=args.draws,
                warmup=args.warmup,
                seed=seed,
                progress=False,
                map_result=fits[name],
                program_cache=cache,
            )
            walls.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
            print(name, f"NUTS run {seed}: {walls[-1]:.1f} s ({cpus[-1]:.1f} s CPU)", flush=True)
        # the sampler's likelihood arrays (run_nuts builds them first: for the correlated
        # model the crossings' factorisation), timed apart
        c = time.process_time()
        whitened, t_whiten = timed(model.whiten, fits[name]["_vec"], fits[name]["_cov"])
        cpu_whiten = time.process_time() - c
        # diagnostics from the draws alone (the per-ring log-likelihood of LOO is not
        # timed here: at the full rate it costs one series pass per draw)
        draws = posterior_draws(model, mcmc)
        idata = az.from_dict(posterior={k: draws[k] for k, _ in model.layout()})
        res[name] = {
            "nuts_first_s": walls[0],
            "nuts_warm_s": walls[1],
            "nuts_first_cpu_s": cpus[0],
            "nuts_warm_cpu_s": cpus[1],
            "whiten_s": t_whiten,
            "whiten_cpu_s": cpu_whiten,
            "gradient_cpu_us": gradient_cost(whitened, args.chains),
            "warm_timing": info["timing"],
            "steps_per_draw": float(np.mean(np.asarray(mcmc.stats["n_steps"]))),
            "mean_step_size": float(np.mean(np.asarray(mcmc.stats["step_size"]))),
            "n_likelihood_samples": info["n_likelihood_samples"],
            "max_r_hat": float(az.rhat(idata).to_array().max()),
            "min_ess_bulk": float(az.ess(idata).to_array().min()),
            "divergences": int(np.sum(np.asarray(mcmc.stats["diverging"]))),
        }
        print(name, "NUTS", json.dumps(res[name], indent=1), flush=True)
    for k in ("nuts_warm_s", "nuts_warm_cpu_s", "steps_per_draw", "gradient_cpu_us"):
        res[f"ratio_{k}_correlated_over_white"] = res["correlated"][k] / res["white"][k]
    return res


def gradient_cost(whitened, chains: int, n: int = 2000, repeats: int = 3) -> float:
    """CPU microseconds of one value-and-gradient of the sampler's potential, all chains
    vectorized, inside a compiled loop (no dispatch): the sampler's cost per step."""
    import jax
    import jax.numpy as jnp
    from numpyro.infer.util import potential_energy

    def energy(z, arrays, whitening):
        return potential_energy(whitened, (arrays, whitening), {}, {"z": z})

    vg = jax.vmap(jax.value_and_grad(energy), in_axes=(0, None, None))

    @jax.jit
    def loop(z, arrays, whitening):
        return jax.lax.fori_loop(0, n, lambda i, z: z + 1e-9 * vg(z, arrays, whitening)[1], z)

    z = jnp.full((chains, whitened.whitening[0].size), 0.01)
    args = (z, whitened.likelihood_arrays, whitened.whitening)
    loop(*args).block_until_ready()
    c = time.process_time()
    for _ in range(repeats):
        loop(*args).block_until_ready()
    return (time.process_time() - c) / (n * repeats) * 1e6


if __name__ == "__main__":
    main()
