"""NUTS posteriors of a :class:`~beaminfer.infer.models.BeamModel`, as ArviZ InferenceData.

The sampler starts from the MAP fit: the model is whitened with the Laplace
approximation (theta = MAP + L z, L L^T the MAP covariance), so NUTS sees an
O(1), nearly isotropic posterior, and every chain starts from its own
overdispersed draw z ~ N(0, 1.5^2). Warmup is short and trees are shallow.

The chains run through NumPyro's NUTS kernel (:func:`numpyro.infer.hmc.hmc`),
vectorized over chains, in compiled chunks of iterations
(:mod:`beaminfer.infer.programs`: traced once per model structure and kept in the
caller's :class:`~beaminfer.infer.programs.ProgramCache`, in memory and, with a
folder, on disk). ``engine="mcmc"`` runs the same kernel through :class:`numpyro.infer.MCMC`
instead (the benchmark compares the two).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from functools import partial

import jax
import numpy as np

from beaminfer.beams.axes import axis_centred, axis_mean_deg
from beaminfer.constants import (
    NUTS_CHAINS,
    NUTS_DRAWS,
    NUTS_WARMUP,
    RAD_PER_ARCMIN,
)
from beaminfer.formats.provenance import version_attrs
from beaminfer.infer.checks import chi2_check, contraction, unconstrained_message, warn
from beaminfer.infer.fit import fit_map
from beaminfer.infer.models import BeamModel
from beaminfer.infer.params import REPORTED, reported
from beaminfer.infer.programs import STAT_NAMES, ProgramCache

DIAG_VARS = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk")
ENGINES = ("scan", "mcmc")


@dataclass
class NutsDraws:
    """What the sampler returns: whitened draws, per-draw statistics and the whitening.

    Attributes
    ----------
    z : numpy.ndarray
        (chain, draw, n) draws in the whitened coordinates.
    stats : dict
        (chain, draw) arrays of the statistics :data:`~beaminfer.infer.programs.STAT_NAMES`.
    whitening : tuple
        The whitened model's ``(centre, L, ...)``: theta = centre + L z.
    timing : dict
        Wall times (s) of the run.
    """

    z: np.ndarray
    stats: dict
    whitening: tuple
    timing: dict = field(default_factory=dict)


def _initial_params(n: int, chains: int, seed: int) -> np.ndarray:
    """Overdispersed starts: z ~ N(0, 1.5^2) in the whitened coordinates."""
    return 1.5 * np.random.default_rng([seed, 1]).standard_normal((chains, n))


def _run_scan(model, chains, draws, warmup, seed, z0, target_accept, progress, cache):
    from beaminfer.infer.programs import run_chains

    z, stats, timing = run_chains(
        model, chains, draws, warmup, seed, z0, target_accept, progress, cache
    )
    return NutsDraws(z, stats, model.whitening, timing)


def _run_mcmc(model, chains, draws, warmup, seed, z0, target_accept, progress, cache):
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
    return NutsDraws(z, stats, model.whitening)


def run_nuts(
    model: BeamModel,
    *,
    chains: int = NUTS_CHAINS,
    draws: int = NUTS_DRAWS,
    warmup: int = NUTS_WARMUP,
    seed: int = 0,
    progress: bool = True,
    map_result: dict | None = None,
    target_accept: float = 0.8,
    engine: str = "scan",
    program_cache: ProgramCache | None = None,
):
    """Run NUTS on a model, started from its MAP fit.

    Parameters
    ----------
    model : BeamModel
        The model; it is not changed (the sampler runs on ``model.whiten(...)``).
    chains, draws, warmup : int
        Chains (vectorized), draws per chain, warmup iterations per chain.
    seed : int
        The sampler's seed (also of the chains' starting points).
    progress : bool
        Show a progress bar.
    map_result : dict, optional
        A :func:`~beaminfer.infer.fit.fit_map` result; fitted here if not given.
    target_accept : float
        NUTS's target acceptance probability.
    engine : {"scan", "mcmc"}
        The compiled chunks of :mod:`beaminfer.infer.programs`, or
        :class:`numpyro.infer.MCMC` (same kernel).
    program_cache : ProgramCache, optional
        Traced programs to reuse and keep (``"scan"`` engine); None traces them in
        memory for this call only, nothing on disk.

    Returns
    -------
    tuple
        ``(NutsDraws, info)``, info with the timing, the MAP used to start, the
        settings and ``likelihood``: the sampler's likelihood in words, from the
        whitened model's own arrays (:meth:`BeamModel.noise_likelihood_name`).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if map_result is None:
        map_result = fit_map(model)
    vec, cov = map_result["_vec"], map_result["_cov"]
    whitened = model.whiten(vec, cov)
    z0 = _initial_params(len(vec), chains, seed)
    t0 = time.perf_counter()
    runner = _run_scan if engine == "scan" else _run_mcmc
    result = runner(
        whitened, chains, draws, warmup, seed, z0, target_accept, progress, program_cache
    )
    info = {
        "n_likelihood_samples": int(sum(a["obs"].size for a in whitened.likelihood_arrays)),
        "likelihood": whitened.noise_likelihood_name(),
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
    """Natural and reported parameters of every draw.

    Parameters
    ----------
    model : BeamModel
        The model sampled (whitened or not: its layout and nominal centre are used).
    result : NutsDraws
        The sampler's draws, with the whitening they were drawn in.

    Returns
    -------
    dict
        (chain, draw, ...) numpy arrays, by parameter name.
    """
    centre, chol = (np.asarray(a) for a in result.whitening[:2])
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

    ``samples`` holds (chain, draw, ...) arrays of the natural parameters. With the
    correlated noise model a ring-mode term is the ring's Gaussian block; an
    every-circle term is ln p(ring | earlier samples), the celerite conditionals."""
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
            if model.noise == "white":
                ll = jst.norm.logpdf(arr["obs"], mu, arr["sigma"])
                return jax.ops.segment_sum(ll, arr["ring"], num_segments=t.n_rings)
            terms, groups = model.noise_loglike_terms(arr, arr["obs"] - mu)
            if groups is None:  # ring blocks: one term per ring already
                return terms
            return jax.ops.segment_sum(terms, groups, num_segments=t.n_rings)

        if model.noise == "white":
            fn = jax.jit(jax.vmap(loglik))
        else:  # the noise factors as an argument, not folded in as constants
            fn_arr = jax.jit(jax.vmap(lambda d, a, f=loglik: f(d, arr=a), in_axes=(0, None)))
            fn = partial(lambda d, f, a: f(d, a), f=fn_arr, a=arr)
        names = [*model.beam_names, "log_r_k", *([f"offset_{i}"] if model.pointing else [])]
        # correlated: the noise terms of a batch of draws are held at once (draws x
        # samples), so the draws go in batches of at most LOGLIK_BATCH_VALUES values
        step = None if model.noise == "white" else max(1, LOGLIK_BATCH_VALUES // max(t.n, 1))
        out[f"obs_{i}"] = np.stack(
            [_in_batches(fn, {k: samples[k][c] for k in names}, step) for c in range(chains)]
        )
    return out


#: the most values (draws x samples) of one batch of the per-ring log-likelihood
LOGLIK_BATCH_VALUES = 20_000_000


def _in_batches(fn, draws: dict, step: int | None) -> np.ndarray:
    """``fn`` of the draws (leading axis) in batches of ``step`` (None: all at once)."""
    size = len(next(iter(draws.values())))
    if step is None or step >= size:
        return np.asarray(fn(draws))
    parts = [
        np.asarray(fn({k: v[a : a + step] for k, v in draws.items()})) for a in range(0, size, step)
    ]
    return np.concatenate(parts)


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
        **version_attrs(),
        "model": model.kind,
        "pointing": int(model.pointing),
        "smearing": int(model.smearing),
        "files": [t.path for t in model.transits],
        "events": [t.event for t in model.transits],
        "planets": [t.planet for t in model.transits],
        "mean_distance_km": [t.mean_distance_km for t in model.transits],
        "disc_area_km2": [float(t.attrs.get("disc_area_km2", np.nan)) for t in model.transits],
        "noise_sigma_mk": [t.sigma_mk for t in model.transits],
        "noise_model": model.noise,
        "noise_json": json.dumps(
            {
                **model.noise_record(),
                "likelihood": info.get("likelihood", model.noise_likelihood_name()),
            }
        ),
        "likelihood": info.get("likelihood", model.noise_likelihood_name()),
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
        "log_likelihood_note": "per ring: the sum over each ring's samples"
        + ("" if model.noise == "white" else f" ({info.get('likelihood', model.noise_line())})"),
    }
    attrs.update(_check_attrs(model, posterior, info))
    attrs.update(extra_attrs or {})
    idata.posterior.attrs.update(attrs)
    return idata


def draws_contraction(model: BeamModel, draws: dict) -> dict:
    """Prior-to-posterior contraction ``1 - var_post / var_prior`` of the draws.

    Parameters
    ----------
    model : BeamModel
        The model sampled (its layout and prior).
    draws : dict
        (chain, draw, ...) arrays of the natural parameters
        (:func:`posterior_draws`).

    Returns
    -------
    dict
        :func:`~beaminfer.infer.checks.contraction` with the draws' variance
        (over all chains and draws) as the posterior variance.
    """
    _, sd = model.prior_vectors()
    var = []
    for name, _ in model.layout():
        x = np.asarray(draws[name], dtype=float)
        x = x.reshape(x.shape[0] * x.shape[1], -1)
        var.append(x.var(axis=0))
    return contraction(model.layout(), np.concatenate(var), sd)


def _check_attrs(model: BeamModel, posterior: dict, info: dict) -> dict:
    """Posterior attributes for :func:`summarize`'s checks: contraction, the MAP's chi2."""
    out = {"contraction_json": json.dumps(draws_contraction(model, posterior))}
    fit = info.get("map") or {}
    if "chi2_dof" in fit and "dof" in fit:
        out["map_chi2_dof"] = float(fit["chi2_dof"])
        out["map_dof"] = float(fit["dof"])
    return out


def summarize(idata, *, quiet: bool = False) -> tuple:
    """(pandas DataFrame, dict): mean, sd, 94 % HDI, R-hat, ESS bulk/tail; divergences; checks.

    epsilon is an axis angle (period 180 deg): its row takes circular statistics.
    The draws are centred on their doubled-angle circular mean
    (:func:`~beaminfer.beams.axes.axis_mean_deg`), i.e. each is moved by a
    multiple of 180 deg to within 90 deg of it, before the moments, HDI, R-hat
    and ESS; the row is then shifted by 180 deg where needed so that its mean lies
    in (-90, 90] (the HDI may then reach past +-90 deg: it is an arc through +-90).

    Parameters
    ----------
    idata : arviz.InferenceData
        A posterior of :func:`to_inference_data`.
    quiet : bool
        Do not print the checks' warnings on stderr.

    Returns
    -------
    tuple
        ``(DataFrame, diagnostics)``; the diagnostics hold ``divergences``,
        ``max_r_hat``, ``min_ess_bulk``, ``min_ess_tail`` and, where the posterior
        records them, ``contraction`` and ``constrained`` (the draws'
        prior-to-posterior contraction, :mod:`beaminfer.infer.checks`),
        ``chi2_dof``, ``chi2_band`` and ``chi2_outside_band`` (the MAP's), and
        ``warnings``. An unconstrained posterior is said on stderr unless ``quiet``
        (a chi2/DOF outside its band was said by the MAP fit already).
    """
    import arviz as az
    import pandas as pd

    names = [v for v in DIAG_VARS if v in idata.posterior]
    linear = [v for v in names if v != "eps_deg"]
    df = az.summary(idata, var_names=linear, hdi_prob=0.94, round_to="none")
    if "eps_deg" in names:
        eps = _eps_summary(idata.posterior["eps_deg"])
        before = names[: names.index("eps_deg")]
        at = sum(1 for idx in df.index if str(idx).split("[")[0] in before)
        df = pd.concat([df.iloc[:at], eps, df.iloc[at:]])
    div = int(np.asarray(idata.sample_stats["diverging"]).sum())
    diag = {
        "divergences": div,
        "max_r_hat": float(df["r_hat"].max()),
        "min_ess_bulk": float(df["ess_bulk"].min()),
        "min_ess_tail": float(df["ess_tail"].min()),
    }
    diag.update(_checks(idata.posterior.attrs))
    if "eps_deg" in names:
        diag["eps_deg_statistics"] = "circular (axial, period 180 deg)"
    if not quiet and diag.get("constrained") is False:
        warn(unconstrained_message(diag["contraction"], "posterior"))
    return df, diag


def _eps_summary(eps):
    """The ArviZ summary row of epsilon draws, by circular (axial) statistics."""
    import arviz as az

    values = np.asarray(eps.values, dtype=float)
    centred = axis_centred(values, axis_mean_deg(values))
    row = az.summary({"eps_deg": centred}, var_names=["eps_deg"], hdi_prob=0.94, round_to="none")
    shift = -180.0 * np.floor((row["mean"].iloc[0] + 90.0) / 180.0)  # mean into [-90, 90)
    if row["mean"].iloc[0] + shift == -90.0:
        shift += 180.0  # ... and then into (-90, 90]
    for col in ("mean", "hdi_3%", "hdi_97%"):
        row[col] = row[col] + shift
    return row


def _checks(attrs) -> dict:
    """The posterior's checks from its attributes (:func:`to_inference_data`)."""
    out, messages = {}, []
    if "contraction_json" in attrs:
        contr = json.loads(str(attrs["contraction_json"]))
        message = unconstrained_message(contr, "posterior")
        out["contraction"] = contr
        out["constrained"] = message is None
        messages += [message] if message else []
    if "map_chi2_dof" in attrs and "map_dof" in attrs:
        chi2 = chi2_check(float(attrs["map_chi2_dof"]), float(attrs["map_dof"]))
        out["chi2_dof"] = float(attrs["map_chi2_dof"])
        out["chi2_band"] = chi2["band"]
        out["chi2_outside_band"] = chi2["outside"]
        messages += [chi2["message"]] if chi2["outside"] else []
    if out:
        out["warnings"] = messages
    return out


__all__ = ["run_nuts", "to_inference_data", "summarize", "REPORTED"]
