"""NUTS posteriors of a :class:`~beaminfer.infer.models.BeamModel`, as ArviZ InferenceData.

The sampler starts from the MAP fit: the model is whitened with the Laplace
approximation (theta = MAP + L z, L L^T the MAP covariance), so NUTS sees an
O(1), nearly isotropic posterior, and every chain starts from its own
overdispersed draw z ~ N(0, 1.5^2). Warmup is short and trees are shallow.

The chains run through NumPyro's NUTS kernel (:func:`numpyro.infer.hmc.hmc`),
vectorized over chains, in compiled chunks of iterations (:mod:`.programs`: traced
once per model structure, kept for the process and, with a cache directory, on
disk). ``engine="mcmc"`` runs the same kernel through :class:`numpyro.infer.MCMC`
instead (the benchmark compares the two).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax
import numpy as np

from beaminfer import __version__
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.infer.fit import fit_map
from beaminfer.infer.models import BeamModel
from beaminfer.infer.params import REPORTED, reported
from beaminfer.infer.programs import STAT_NAMES

DIAG_VARS = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk")
ENGINES = ("scan", "mcmc")


@dataclass
class NutsDraws:
    """What the sampler returns: whitened draws z (chain, draw, n) and per-draw statistics."""

    z: np.ndarray
    stats: dict
    timing: dict = field(default_factory=dict)


def _initial_params(n: int, chains: int, seed: int) -> np.ndarray:
    """Overdispersed starts: z ~ N(0, 1.5^2) in the whitened coordinates."""
    return 1.5 * np.random.default_rng([seed, 1]).standard_normal((chains, n))


def _run_scan(model, chains, draws, warmup, seed, z0, target_accept, progress):
    from beaminfer.infer.programs import run_chains

    z, stats, timing = run_chains(model, chains, draws, warmup, seed, z0, target_accept, progress)
    return NutsDraws(z, stats, timing)


def _run_mcmc(model, chains, draws, warmup, seed, z0, target_accept, progress):
    from numpyro.infer import MCMC, NUTS

    mcmc = MCMC(
        NUTS(model, target_accept_prob=target_accept),
        num_warmup=warmup,
        num_samples=draws,
        num_chains=chains,
        chain_method="vectorized",
        progress_bar=progress,
    )
    fields = (
        "diverging",
        "num_steps",
        "energy",
        "potential_energy",
        "accept_prob",
        "adapt_state.step_size",
    )
    mcmc.run(
        jax.random.PRNGKey(seed),
        model.likelihood_arrays,
        model.whitening,
        init_params={"z": z0},
        extra_fields=fields,
    )
    z = np.asarray(mcmc.get_samples(group_by_chain=True)["z"])
    ex = mcmc.get_extra_fields(group_by_chain=True)
    stats = {name: np.asarray(ex[f]) for name, f in zip(STAT_NAMES, fields, strict=True)}
    stats["lp"] = -stats["lp"]
    return NutsDraws(z, stats)


def run_nuts(
    model: BeamModel,
    *,
    chains: int = 4,
    draws: int = 1000,
    warmup: int = 500,
    seed: int = 0,
    progress: bool = True,
    map_result: dict | None = None,
    target_accept: float = 0.8,
    engine: str = "scan",
):
    """Run NUTS; returns (NutsDraws, info) with the timing and the MAP used to start."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if map_result is None:
        map_result = fit_map(model)
    vec, cov = map_result["_vec"], map_result["_cov"]
    model.whiten(vec, cov)
    z0 = _initial_params(len(vec), chains, seed)
    t0 = time.perf_counter()
    runner = _run_scan if engine == "scan" else _run_mcmc
    result = runner(model, chains, draws, warmup, seed, z0, target_accept, progress)
    info = {
        "n_likelihood_samples": int(sum(a["obs"].size for a in model.likelihood_arrays)),
        "timing": result.timing or {"nuts_s_including_compile": time.perf_counter() - t0},
        "engine": engine,
        "map": map_result,
        "seed": seed,
        "chains": chains,
        "draws": draws,
        "warmup": warmup,
    }
    return result, info


def posterior_draws(model: BeamModel, result: NutsDraws) -> dict:
    """Natural and reported parameters of every draw, (chain, draw, ...) numpy arrays."""
    centre, chol = (np.asarray(a) for a in model.whitening[:2])
    theta = centre + result.z @ chol.T
    lead = theta.shape[:-1]
    out, k = {}, 0
    for name, shape in model.layout():
        size = int(np.prod(shape)) if shape else 1
        block = theta[..., k : k + size]
        out[name] = block.reshape(*lead, *shape) if shape else block[..., 0]
        k += size
    out.update(
        reported(
            {**{k: out[k] for k in model.beam_names}, "log_r_k": out["log_r_k"]},
            model.x_star_nominal,
            model.y_star_nominal,
            np,
        )
    )
    return out


def _ring_log_likelihood(model: BeamModel, samples: dict, chains: int) -> dict:
    """Log-likelihood summed per ring (dims chain, draw, ring) for each transit.

    ``samples`` holds (chain, draw, ...) arrays of the natural parameters."""
    import jax.scipy.stats as jst

    from beaminfer.infer.physics import transit_model

    out = {}
    for i, (t, arr) in enumerate(zip(model.transits, model.arrays, strict=True)):

        def loglik(draw, i=i, t=t, arr=arr):
            nat = {k: draw[k] for k in model.beam_names}
            off = draw[f"offset_{i}"] * RAD_PER_ARCMIN if model.pointing else None
            mu = transit_model(
                nat,
                arr,
                model.x_star_nominal,
                model.y_star_nominal,
                draw["log_r_k"][i],
                off,
                model.smear_nodes,
            )
            ll = jst.norm.logpdf(arr["obs"], mu, arr["sigma"])
            return jax.ops.segment_sum(ll, arr["ring"], num_segments=t.n_rings)

        fn = jax.jit(jax.vmap(loglik))
        names = [*model.beam_names, "log_r_k", *([f"offset_{i}"] if model.pointing else [])]
        out[f"obs_{i}"] = np.stack(
            [np.asarray(fn({k: samples[k][c] for k in names})) for c in range(chains)]
        )
    return out


def to_inference_data(model: BeamModel, result: NutsDraws, info: dict, extra_attrs=None):
    """ArviZ InferenceData: posterior, sample_stats, observed_data, log_likelihood (per ring)."""
    import arviz as az

    posterior = posterior_draws(model, result)
    ll = _ring_log_likelihood(model, posterior, info["chains"])
    dims = {"log_r_k": ["transit"], "r_k_mk": ["transit"]}
    dims.update({f"offset_{i}": [f"ring_{i}", "axis"] for i in range(model.n_transits)})
    dims.update({f"obs_{i}": [f"ring_{i}"] for i in range(model.n_transits)})
    dims.update({f"tod_{i}": [f"sample_{i}"] for i in range(model.n_transits)})
    idata = az.from_dict(
        posterior=posterior,
        sample_stats=result.stats,
        log_likelihood=ll,
        observed_data={f"tod_{i}": t.obs_mk for i, t in enumerate(model.transits)},
        dims=dims,
    )
    attrs = {
        "beaminfer_version": __version__,
        "model": model.kind,
        "pointing": int(model.pointing),
        "smearing": int(model.smearing),
        "files": [t.path for t in model.transits],
        "events": [t.event for t in model.transits],
        "planets": [t.planet for t in model.transits],
        "mean_distance_km": [t.mean_distance_km for t in model.transits],
        "disc_area_km2": [float(t.attrs.get("disc_area_km2", np.nan)) for t in model.transits],
        "noise_sigma_mk": [t.sigma_mk for t in model.transits],
        "x_star_nominal": model.x_star_nominal,
        "y_star_nominal": model.y_star_nominal,
        "seed": info["seed"],
        "chains": info["chains"],
        "draws": info["draws"],
        "warmup": info["warmup"],
        "nuts_engine": info.get("engine", "scan"),
        **info["timing"],
        "tod_seeds": [int(t.attrs.get("seed", -1)) for t in model.transits],
        "scenario_toml": str(model.transits[0].attrs.get("scenario_toml", "")),
        "log_likelihood_note": "per ring: the sum over each ring's samples",
    }
    attrs.update(extra_attrs or {})
    idata.posterior.attrs.update(attrs)
    return idata


def summarize(idata) -> tuple:
    """(pandas DataFrame, dict): mean, sd, 94 % HDI, R-hat, ESS bulk/tail; divergences."""
    import arviz as az

    names = [v for v in DIAG_VARS if v in idata.posterior]
    df = az.summary(idata, var_names=names, hdi_prob=0.94, round_to="none")
    div = int(np.asarray(idata.sample_stats["diverging"]).sum())
    return df, {
        "divergences": div,
        "max_r_hat": float(df["r_hat"].max()),
        "min_ess_bulk": float(df["ess_bulk"].min()),
        "min_ess_tail": float(df["ess_tail"].min()),
    }


def converged(diag: dict, r_hat: float = 1.01, ess: float = 400.0) -> bool:
    """The convergence bar: R-hat <= 1.01, ESS bulk and tail >= 400, no divergence."""
    return (
        diag["max_r_hat"] <= r_hat
        and diag["min_ess_bulk"] >= ess
        and diag["min_ess_tail"] >= ess
        and diag["divergences"] == 0
    )


__all__ = ["run_nuts", "to_inference_data", "summarize", "converged", "REPORTED"]
