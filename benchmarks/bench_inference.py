"""Inference speed on the paper's Jupiter I case: MAP fit vs scipy curve_fit (the method
existing in-flight beam fitters use), NUTS (numpyro) vs emcee (effective samples/s).

Each figure is given as wall time and as the process's CPU time (all threads,
``time.process_time``): on a shared machine the wall time also counts the waits for a core.

Run: python benchmarks/bench_inference.py   (figures go to docs/benchmarks.md)
"""

from __future__ import annotations

import platform
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import arviz as az
    import emcee
    import jax
    import jax.numpy as jnp
    from scipy.optimize import curve_fit

    from beaminfer.config.scenario import load
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.sample import run_nuts, summarize, to_inference_data
    from beaminfer.runtime import configure
    from beaminfer.simulate.run import simulate

    configure()

    print(
        f"# {time.strftime('%Y-%m-%d %H:%M')} {platform.machine()} "
        f"jax {jax.__version__}, cpu devices {jax.device_count()}"
    )
    with tempfile.TemporaryDirectory() as d:
        path = simulate(load(ROOT / "models/paper_jupiter1_elliptical.toml"), d, progress=False)[0]
        tr = load_transits([path])
        model = BeamModel("elliptical", tr)
        t, c = time.perf_counter(), time.process_time()
        fit = fit_map(model)
        t_first, c_first = time.perf_counter() - t, time.process_time() - c
        t, c = time.perf_counter(), time.process_time()
        for _ in range(5):
            fit = fit_map(model)
        t_map, c_map = (time.perf_counter() - t) / 5, (time.process_time() - c) / 5
        print(
            f"MAP fit (beaminfer, LM + JAX Jacobian): first call {t_first:.2f} s "
            f"(cpu {c_first:.2f} s; incl. compile), then {t_map:.3f} s (cpu {c_map:.3f} s); "
            f"chi2/DOF {fit['chi2_dof']:.4f}"
        )

        # scipy curve_fit on the same data and model (numpy), as existing fitters do
        t0 = tr[0]
        xs, ys = model.x_star_nominal, model.y_star_nominal

        def f(xy, dx, dy, log_sigma, g1, g2, log_rk):
            nat = {"dx_arcmin": dx, "dy_arcmin": dy, "log_sigma": log_sigma, "g1": g1, "g2": g2}
            from beaminfer.infer.physics import transit_model

            arr = {"x_t": xy[0], "y_t": xy[1], "dist_corr": t0.dist_corr}
            return np.asarray(transit_model(nat, arr, xs, ys, log_rk))

        p0 = model.initial_vector()
        t, c = time.perf_counter(), time.process_time()
        popt, pcov = curve_fit(
            f,
            np.stack([t0.x_t, t0.y_t]),
            t0.obs_mk,
            p0=p0,
            sigma=np.full(t0.n, t0.sigma_mk),
            absolute_sigma=True,
        )
        t_cf, c_cf = time.perf_counter() - t, time.process_time() - c
        err_cf = np.sqrt(np.diag(pcov))
        err_map = np.sqrt(np.diag(fit["_cov"]))
        print(
            f"scipy curve_fit: {t_cf:.3f} s (cpu {c_cf:.3f} s); max |error ratio - 1| vs "
            f"beaminfer MAP {np.max(np.abs(err_cf / err_map - 1)):.3f}; ratio MAP/curve_fit "
            f"time {t_map / t_cf:.2f} (cpu {c_map / c_cf:.2f})"
        )

        c = time.process_time()
        mcmc, info = run_nuts(
            model,
            chains=4,
            draws=1000,
            warmup=500,
            seed=0,
            progress=False,
            map_result=fit,
        )
        c_nuts = time.process_time() - c
        info.update(info["timing"])
        idata = to_inference_data(model, mcmc, info)
        df, diag = summarize(idata)
        ess = diag["min_ess_bulk"]
        nuts_rate = ess / info["sampling_s"]
        t_warm = info["warmup_s_including_compile"]
        print(
            f"NUTS 4 x (500 + 1000): warmup incl. compile {t_warm:.1f}"
            f" s, sampling {info['sampling_s']:.1f} s, min ESS_bulk {ess:.0f} "
            f"-> {nuts_rate:.0f} ESS/s (sampling), "
            f"{ess / (info['sampling_s'] + info['warmup_s_including_compile']):.0f} ESS/s (all); "
            f"cpu {c_nuts:.1f} s in all -> {ess / c_nuts:.0f} ESS per cpu s"
        )

        mean, sd = model.prior_vectors()
        resid = jax.jit(lambda v: jnp.concatenate([model.data_residuals(v), (v - mean) / sd]))

        def logp(v):
            return -0.5 * float(jnp.sum(resid(jnp.asarray(v)) ** 2))

        nw, nstep = 24, 1500
        start = fit["_vec"] + 1e-3 * np.random.default_rng(0).normal(size=(nw, p0.size)) * err_map
        sampler = emcee.EnsembleSampler(nw, p0.size, logp)
        t, c = time.perf_counter(), time.process_time()
        sampler.run_mcmc(start, nstep, progress=False)
        t_em, c_em = time.perf_counter() - t, time.process_time() - c
        chain = sampler.get_chain(discard=500)
        ess_em = float(
            np.min(az.ess(az.convert_to_dataset(np.swapaxes(chain, 0, 1))).to_array().values)
        )
        em_rate = ess_em / t_em
        print(
            f"emcee {nw} walkers x {nstep}: {t_em:.1f} s (cpu {c_em:.1f} s), min ESS "
            f"{ess_em:.0f} -> {em_rate:.1f} ESS/s; NUTS/emcee ESS/s ratio "
            f"{nuts_rate / em_rate:.1f} (sampling), "
            f"{ess / (info['sampling_s'] + t_warm) / em_rate:.1f} (all), "
            f"{(ess / c_nuts) / (ess_em / c_em):.1f} (all, per cpu s)"
        )


if __name__ == "__main__":
    main()
