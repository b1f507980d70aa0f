"""One simulation of a validation ensemble: draw or fix the truth, simulate, sample, rank.

A simulation is a pure function of an :class:`~beaminfer.products.calibration.config.EnsembleConfig`
and its index: the truth, the noise and the sampler seed all derive from
``(config.seed, index)``, so a rerun or a retried task reproduces the same result.
The result is a small JSON-able dict; :func:`beaminfer.workflow.validate.ensemble.run_ensemble`
schedules the simulations on Dask. Everything stays in memory: the simulated TOD is
fitted as a Dataset, no file is written.

In SBC mode the truth is drawn from the inference prior in the natural
coordinates (``dx_arcmin, dy_arcmin, log_sigma, g1, g2, log_r_k``): the beam is
simulated with the drawn (sigma, r, eps, x*, y*) and the planet signal is scaled
so that its peak at the mean distance is the drawn r_k. The TOD keeps the
scenario's design centroid as its nominal one, so the prior is centred on the
design, not on the truth. In coverage mode the truth is the scenario's beam and
brightness and only the noise changes.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from beaminfer.beams import registry
from beaminfer.config.scenario import loads, with_overrides
from beaminfer.errors import BeamInferError
from beaminfer.formats.diagnostics import converged
from beaminfer.formats.tod import load_transit
from beaminfer.infer.params import natural, reported
from beaminfer.products.calibration.config import INTERVALS, EnsembleConfig, param_names
from beaminfer.runtime import enable_float64
from beaminfer.workflow.validate.hermite_truth import simulate_hermite


@dataclass(frozen=True)
class Scene:
    """The scenario, its mission geometry and the transit an ensemble simulates."""

    scenario: object
    geometry: object
    planet: str
    number: int
    ring_ids: object


def build_scene(cfg: EnsembleConfig) -> Scene:
    """Parse the scenario, build its mission geometry and find the transit (the slow part).

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.

    Returns
    -------
    Scene
        What every simulation of the ensemble shares.

    Raises
    ------
    BeamInferError
        The planet has fewer transits than the one asked for.
    """
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.transits import find_transits

    sc = loads(cfg.scenario_toml, "<ensemble scenario>")
    planet = cfg.planet or sc.targets.planets[0]
    number = cfg.transit or sc.targets.transits[0]
    geom = build_geometry(sc, planets=[planet])
    h = math.radians(sc.scanning.patch_half_width_deg)
    found = find_transits(geom, planet, sc.beam.x_star, h)
    if number > len(found):
        raise BeamInferError(
            f"{planet} has only {len(found)} transit(s) in this mission, transit {number} asked for"
        )
    return Scene(sc, geom, planet, number, found[number - 1])


def rank_statistics(draws: np.ndarray, truth: float, n_ranks: int) -> dict:
    """Rank of ``truth`` among ``n_ranks`` evenly thinned draws, and interval membership.

    Parameters
    ----------
    draws : numpy.ndarray
        (chain, draw) posterior draws of one parameter.
    truth : float
        The true value.
    n_ranks : int
        L, the number of thinned draws.

    Returns
    -------
    dict
        ``rank``: the number of thinned draws below the truth (0..L, uniform for a
        calibrated posterior); ``u``: the fraction of all draws below it; ``inside``:
        whether the truth lies in each central p interval (|u - 1/2| <= p/2);
        the draws' ``mean`` and ``sd``.
    """
    flat = np.asarray(draws, dtype=float).ravel()
    idx = np.round(np.linspace(0, flat.size - 1, n_ranks)).astype(int)
    thinned = flat[idx]
    u = float(np.mean(flat < truth))
    return {
        "rank": int(np.sum(thinned < truth)),
        "u": u,
        "inside": {f"{p:.2f}": bool(abs(u - 0.5) <= p / 2) for p in INTERVALS},
        "mean": float(flat.mean()),
        "sd": float(flat.std(ddof=1)),
    }


class SimulationRunner:
    """Runs the simulations of one ensemble, building what they share once.

    One runner lives in each Dask worker (see
    :mod:`beaminfer.workflow.validate.ensemble`) or in the calling process: it builds
    the :class:`Scene`, the beam prior and the traced NUTS programs on first use and
    keeps them for the next simulations. It pickles without that state.

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.
    """

    def __init__(self, cfg: EnsembleConfig):
        self.cfg = cfg
        self._scene: Scene | None = None
        self._beam_prior = None
        self._program_cache = None
        # a worker with several task threads shares one runner: build its state once
        self._building = threading.RLock()

    def __getstate__(self):
        return {"cfg": self.cfg}

    def __setstate__(self, state):
        self.__init__(state["cfg"])

    @property
    def scene(self) -> Scene:
        """The ensemble's :class:`Scene`, built on first use."""
        with self._building:
            if self._scene is None:
                self._scene = build_scene(self.cfg)
        return self._scene

    @property
    def program_cache(self):
        """The traced NUTS programs (user cache folder), made on first use."""
        with self._building:
            if self._program_cache is None:
                from beaminfer.infer.batched import use_jitted_programs
                from beaminfer.infer.products import enable_compile_cache

                self._program_cache = use_jitted_programs(enable_compile_cache())
        return self._program_cache

    def _transit_data(self, ds, noise_scale: float):
        td = load_transit(ds)
        if noise_scale != 1.0:
            td = dataclasses.replace(td, sigma_mk=td.sigma_mk * noise_scale)
        return td

    def _prior(self, td):
        from beaminfer.infer.models import BeamModel

        return BeamModel(self.cfg.model, [td], priors=self.scene.scenario.priors).prior

    def model_options(self, td) -> dict:
        """The fitted model's priors and noise model (the ensemble's ``noise``) for ``td``.

        With ``noise_scale_in_likelihood`` the correlated model's white level is scaled
        as the white model's sigma is; the 1/f parameters are the TOD's.
        """
        from beaminfer.infer.noise_cov import noise_spec

        spec = dataclasses.replace(noise_spec(td.attrs, td.time_s), sigma_mk=td.sigma_mk)
        return {
            "priors": self.scene.scenario.priors,
            "noise": self.cfg.noise,
            "noise_specs": (spec,),
        }

    def beam_prior(self):
        """The prior of the model for a design-beam transit (its beam part is data-independent).

        Returns
        -------
        PriorSpec
            Means and standard deviations of the natural parameters.
        """
        with self._building:
            if self._beam_prior is None:
                from beaminfer.simulate.run import simulate_transit

                s = self.scene
                ds = simulate_transit(s.scenario, s.geometry, s.planet, s.number, s.ring_ids, 0)
                self._beam_prior = self._prior(self._transit_data(ds, 1.0))
        return self._beam_prior

    def simulate(self, index: int):
        """Simulate simulation ``index``.

        Parameters
        ----------
        index : int
            The simulation's number in the ensemble.

        Returns
        -------
        tuple
            ``(truth, transit, sim_seed)``: the true natural parameters, the
            :class:`~beaminfer.formats.tod.TransitData` to fit and the noise seed.
        """
        from beaminfer.simulate.run import simulate_transit

        if registry.order_of(self.cfg.model):  # the beam shape fixed (hermite_truth)
            return simulate_hermite(self, index)
        cfg, s = self.cfg, self.scene
        sc = s.scenario
        x0, y0 = sc.beam.x_star, sc.beam.y_star
        rng = np.random.default_rng([cfg.seed, index, 7])
        z = {k: float(rng.standard_normal()) for k in param_names(cfg.model)}
        sim_seed = int(np.random.default_rng([cfg.seed, index, 11]).integers(2**31))
        if cfg.mode == "sbc":
            # the beam part of the prior depends only on the priors and the nominal centroid
            spec = self.beam_prior()
            nat = {k: spec.mean[k] + spec.sd[k] * z[k] for k in param_names(cfg.model)[:-1]}
            beam = reported(nat, x0, y0, math)
            if cfg.model == "circular":
                beam["r"], beam["eps_deg"] = 1.0, 0.0
            sim_sc = with_overrides(sc, beam=beam)
        else:
            sim_sc = sc
        ds = simulate_transit(sim_sc, s.geometry, s.planet, s.number, s.ring_ids, sim_seed)
        ds.attrs["x_star_nominal"], ds.attrs["y_star_nominal"] = x0, y0
        spec = self._prior(self._transit_data(ds, 1.0))
        b = sim_sc.beam
        truth = natural(
            {
                "sigma_arcmin": b.sigma_arcmin,
                "r": b.r,
                "eps_deg": b.eps_deg,
                "x_star": b.x_star,
                "y_star": b.y_star,
            },
            x0,
            y0,
        )
        if cfg.mode == "sbc":
            log_rk = float(spec.mean["log_r_k"][0] + spec.sd["log_r_k"] * z["log_r_k"])
            scale = math.exp(log_rk) / float(ds.attrs["true_r_k_mk"])
            ds["signal_mk"] = ds["signal_mk"] * scale
            ds["total_mk"] = ds["signal_mk"] + ds["noise_mk"]
            ds.attrs["true_r_k_mk"] = math.exp(log_rk)
            ds.attrs["t_b_k"] = float(ds.attrs["t_b_k"]) * scale
        truth["log_r_k"] = math.log(float(ds.attrs["true_r_k_mk"]))
        td = self._transit_data(ds, cfg.noise_scale_in_likelihood)
        truth = {k: truth[k] for k in param_names(cfg.model)}
        return truth, td, sim_seed

    def _prepare(self):
        """Float64 and the program cache (a Dask worker skips the command entry point)."""
        enable_float64()
        return self.program_cache  # also switches JAX's compilation cache on

    def _fit(self, index: int) -> tuple:
        """Simulate ``index`` and fit its MAP: (truth, transit, sim_seed, model, fit, seed)."""
        from beaminfer.infer.fit import fit_map
        from beaminfer.infer.models import BeamModel

        truth, td, sim_seed = self.simulate(index)
        model = BeamModel(self.cfg.model, [td], **self.model_options(td))
        seed = int(np.random.default_rng([self.cfg.seed, index, 13]).integers(2**31))
        return truth, td, sim_seed, model, fit_map(model), seed

    def run(self, index: int) -> dict:
        """Simulate, fit and sample simulation ``index``; a result dict, never an exception.

        A sampler that does not meet the convergence bar is recorded with
        ``converged = False``; a simulation that fails outright (MAP diverged, no
        samples) is recorded with ``status = "failed"`` and the error.

        Parameters
        ----------
        index : int
            The simulation's number in the ensemble.

        Returns
        -------
        dict
            JSON-able: index, config digest, status, convergence, per-parameter ranks.
        """
        program_cache = self._prepare()
        from beaminfer.infer.sample import run_nuts

        cfg = self.cfg
        t0 = time.perf_counter()
        rec = {"index": int(index), "config_digest": cfg.digest()}
        try:
            truth, td, sim_seed, model, fit, seed = self._fit(index)
            mcmc, info = run_nuts(
                model,
                chains=cfg.chains,
                draws=cfg.draws,
                warmup=cfg.warmup,
                seed=seed,
                progress=False,
                map_result=fit,
                program_cache=program_cache,
            )
            rec.update(self._record(truth, td, sim_seed, model, fit, mcmc, info["likelihood"]))
        except _FAILURES as exc:
            rec.update(_failed(exc))
        rec["wall_s"] = time.perf_counter() - t0
        return rec

    def run_block(
        self, indices, nuts_batch: int | None = None, map_batch: int | None = None
    ) -> list[dict]:
        """Simulations ``indices`` with their MAP and NUTS fits batched: a result each, in order.

        Each simulation is simulated on its own; their MAP fits run in one vectorized
        program (:func:`~beaminfer.infer.batched_fit.fit_map_batched`, ``map_batch``
        per program), and then their NUTS fits
        (:func:`~beaminfer.infer.batched.run_nuts_batched`, ``nuts_batch`` per
        program); a last, short batch is filled up. A simulation's result is
        :meth:`run`'s (same truth, noise and sampler seed; the same MAP to the
        solvers' tolerance, the same posterior) and depends on the other
        simulations of its block only through the padding and the floating-point
        order, so a block of the same indices reproduces it exactly. A failed
        simulation is recorded as failed, the others go on.

        Parameters
        ----------
        indices : sequence of int
            The simulations of the block.
        nuts_batch : int, optional
            Fits per compiled NUTS program; None:
            :func:`~beaminfer.infer.batched.default_batch_size` (the whole block on
            a GPU, one fit at a time on a CPU).
        map_batch : int, optional
            Fits per compiled MAP program (None: the block's size).

        Returns
        -------
        list of dict
            :meth:`run`'s result per index; ``wall_s`` is the simulation's own
            simulation time plus its share of the block's MAP and NUTS time.
        """
        clock = BlockClock(self)
        program_cache = self._prepare()
        from beaminfer.infer.batched import default_batch_size, run_nuts_batched
        from beaminfer.infer.batched_fit import fit_map_batched
        from beaminfer.infer.models import BeamModel

        cfg = self.cfg
        if self._scene is None:  # the first block of this runner: the mission geometry
            _ = self.scene
            clock.lap("setup_s")
        recs, sims = [], []
        for index in indices:
            t0 = time.perf_counter()
            rec = {"index": int(index), "config_digest": cfg.digest()}
            recs.append(rec)
            try:
                truth, td, sim_seed = self.simulate(index)
                model = BeamModel(cfg.model, [td], **self.model_options(td))
                seed = int(np.random.default_rng([cfg.seed, index, 13]).integers(2**31))
                sims.append((rec, (truth, td, sim_seed, model, seed)))
            except _FAILURES as exc:
                rec.update(_failed(exc))
            rec["wall_s"] = time.perf_counter() - t0
        clock.lap("simulate_s")
        if not sims:
            return clock.stamp(recs)
        t0 = time.perf_counter()
        fits = fit_map_batched(
            [s[3] for _, s in sims],
            batch_size=map_batch or len(indices),
            program_cache=program_cache,
            errors="return",
        )
        ready = []
        for (rec, s), fit in zip(sims, fits, strict=True):
            if isinstance(fit, Exception):
                rec.update(_failed(fit))
            else:
                ready.append((rec, (*s, fit)))
        share = (time.perf_counter() - t0) / len(sims)
        for rec, _ in sims:
            rec["wall_s"] += share
        clock.lap("map_s")
        if not ready:
            return clock.stamp(recs)
        kw = dict(
            chains=cfg.chains,
            draws=cfg.draws,
            warmup=cfg.warmup,
            batch_size=nuts_batch or default_batch_size(len(indices)),
            program_cache=program_cache,
        )
        t0 = time.perf_counter()
        try:
            results = run_nuts_batched(
                [f[3] for _, f in ready],
                seeds=[f[4] for _, f in ready],
                map_results=[f[5] for _, f in ready],
                **kw,
            )
        except _FAILURES:  # one fit cannot be whitened: each on its own, to find which
            results = []
            for rec, f in ready:
                try:
                    results += run_nuts_batched([f[3]], seeds=[f[4]], map_results=[f[5]], **kw)
                except _FAILURES as exc:
                    rec.update(_failed(exc))
                    results.append(None)
        share = (time.perf_counter() - t0) / len(ready)
        clock.lap("nuts_s")
        for (rec, (truth, td, sim_seed, model, _, fit)), res in zip(ready, results, strict=True):
            rec["wall_s"] += share
            if res is None:
                continue
            try:
                rec.update(
                    self._record(truth, td, sim_seed, model, fit, res[0], res[1]["likelihood"])
                )
            except _FAILURES as exc:
                rec.update(_failed(exc))
            rec["batch"] = res[1]["batch_size"]
        clock.lap("record_s")
        return clock.stamp(recs)

    def _record(self, truth, td, sim_seed, model, fit, mcmc, likelihood: str) -> dict:
        """The result fields of a sampled simulation: ranks, R-hat, ESS, convergence
        (``likelihood``: the sampler's, in words)."""
        import arviz as az

        from beaminfer.infer.sample import posterior_draws

        cfg = self.cfg
        post = posterior_draws(model, mcmc)
        params = {}
        for name in param_names(cfg.model):
            x = np.asarray(post[name])
            if x.ndim == 3:  # log_r_k: (chain, draw, transit)
                x = x[..., 0]
            st = rank_statistics(x, truth[name], cfg.n_ranks)
            st["truth"] = truth[name]
            st["r_hat"] = float(az.rhat(x))
            st["ess_bulk"] = float(az.ess(x, method="bulk"))
            st["ess_tail"] = float(az.ess(x, method="tail"))
            params[name] = st
        r_hat = max(p["r_hat"] for p in params.values())
        ess = min(min(p["ess_bulk"], p["ess_tail"]) for p in params.values())
        divergences = int(np.asarray(mcmc.stats["diverging"]).sum())
        bar = {
            "max_r_hat": r_hat,
            "min_ess_bulk": ess,
            "min_ess_tail": ess,
            "divergences": divergences,
        }
        return dict(
            status="ok",
            converged=converged(bar, cfg.r_hat_max, cfg.ess_min),
            max_r_hat=float(r_hat),
            min_ess=float(ess),
            divergences=divergences,
            sim_seed=sim_seed,
            n_samples=int(td.n),
            chi2_dof_map=float(fit["chi2_dof"]),
            likelihood=likelihood,
            map_likelihood=fit.get("map_likelihood", model.noise_likelihood_name()),
            params=params,
        )


class BlockClock:
    """Where a block's time went: wall time per phase, CPU time, programs built.

    Its :meth:`stamp` gives every result of the block a ``block`` entry (the same
    for all): the worker's process id, the block's first index and size, its start
    and end (Unix time), its CPU time, the wall seconds of each phase (``setup_s``:
    the runner's scene and beam prior, first block only; ``simulate_s``, ``map_s``,
    ``nuts_s``, ``record_s``) and ``new_programs``, the compiled programs the block
    added to the runner's cache (a new padded length: loaded from disk or traced).
    The ensemble's timeline (``timeline.json``) is made of these.
    """

    def __init__(self, runner: SimulationRunner):
        self.runner = runner
        self.start_unix = time.time()
        self._t = time.perf_counter()
        self._cpu = time.process_time()  # the process's: all its task threads
        self._programs = self._n_programs()
        self.entry = {"pid": os.getpid(), "start_unix": self.start_unix}

    def _n_programs(self) -> int:
        cache = self.runner._program_cache
        return 0 if cache is None else len(cache.programs)

    def lap(self, phase: str) -> None:
        """Charge the wall time since the last lap to ``phase``."""
        now = time.perf_counter()
        self.entry[phase] = self.entry.get(phase, 0.0) + now - self._t
        self._t = now

    def stamp(self, recs: list[dict]) -> list[dict]:
        """Give each of ``recs`` the block's entry; returns ``recs``."""
        self.entry.update(
            first=int(recs[0]["index"]),
            size=len(recs),
            end_unix=time.time(),
            cpu_s=time.process_time() - self._cpu,
            new_programs=self._n_programs() - self._programs,
        )
        for rec in recs:
            rec["block"] = dict(self.entry)
        return recs


#: what a simulation records as its failure instead of raising
_FAILURES = (BeamInferError, np.linalg.LinAlgError, FloatingPointError, ValueError)


def _failed(exc: Exception) -> dict:
    return {"status": "failed", "converged": False, "error": f"{type(exc).__name__}: {exc}"}
