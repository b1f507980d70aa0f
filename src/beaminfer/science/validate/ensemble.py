"""One simulation of a validation ensemble: draw or fix the truth, simulate, sample, rank.

A simulation is a pure function of an :class:`EnsembleConfig` and its index: the
truth, the noise and the sampler seed all derive from ``(config.seed, index)``,
so a rerun or a retried task reproduces the same result. The result is a small
JSON-able dict; :mod:`beaminfer.science.validate.runner` schedules them on Dask.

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
import hashlib
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError

MODES = ("sbc", "coverage")
INTERVALS = (0.50, 0.68, 0.95)


@dataclass(frozen=True)
class EnsembleConfig:
    """Everything that fixes an ensemble (its hash names the ensemble on disk)."""

    scenario_toml: str
    mode: str = "sbc"
    model: str = "elliptical"
    n_sims: int = 200
    planet: str = ""  # "" = the scenario's first target planet
    transit: int = 0  # 0 = the scenario's first target transit
    chains: int = 2
    draws: int = 500
    warmup: int = 300
    n_ranks: int = 99  # L: thinned draws per simulation; ranks lie in 0..L
    seed: int = 0
    noise_scale_in_likelihood: float = 1.0  # != 1: a deliberately miscalibrated likelihood
    r_hat_max: float = 1.01
    ess_min: float = 100.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise BeamInferError(f"--mode must be one of {MODES}, got {self.mode!r}")
        if self.model not in ("elliptical", "circular"):
            raise BeamInferError(f"--model must be 'elliptical' or 'circular', got {self.model!r}")
        for name, lo in (("n_sims", 1), ("chains", 1), ("draws", 10), ("warmup", 10)):
            if getattr(self, name) < lo:
                raise BeamInferError(f"{name} must be >= {lo}, got {getattr(self, name)}")
        if not 1 <= self.n_ranks <= self.chains * self.draws:
            raise BeamInferError(
                f"n_ranks must lie in [1, chains*draws = {self.chains * self.draws}], "
                f"got {self.n_ranks}"
            )
        if not self.noise_scale_in_likelihood > 0:
            raise BeamInferError("noise_scale_in_likelihood must be > 0")

    def digest(self) -> str:
        """Short hash of what fixes each simulation (all but ``n_sims``: an ensemble can grow).

        Results of another ensemble are never mixed in.
        """
        text = repr(sorted((k, v) for k, v in dataclasses.asdict(self).items() if k != "n_sims"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# One entry per worker process and scenario: the mission geometry is the slow part.
_CACHE: dict[str, tuple] = {}


def _setup(cfg: EnsembleConfig):
    key = hashlib.sha256(cfg.scenario_toml.encode()).hexdigest()
    if key not in _CACHE:
        from beaminfer.config.scenario import loads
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
                f"{planet} has only {len(found)} transit(s) in this mission, transit {number} "
                "asked for"
            )
        _CACHE[key] = (sc, geom, planet, number, found[number - 1])
    return _CACHE[key]


def param_names(model: str) -> tuple[str, ...]:
    """Natural parameters that are ranked (one transit: one log_r_k)."""
    from beaminfer.infer.params import BEAM_NAMES

    return (*BEAM_NAMES[model], "log_r_k")


def beam_from_natural(nat: dict, x_star0: float, y_star0: float) -> dict:
    """Scenario ``[beam]`` values (sigma, r, eps, x*, y*) of natural beam parameters."""
    g1, g2 = float(nat.get("g1", 0.0)), float(nat.get("g2", 0.0))
    return {
        "sigma_arcmin": math.exp(nat["log_sigma"]),
        "r": math.exp(math.hypot(g1, g2)),
        "eps_deg": math.degrees(0.5 * math.atan2(g2, g1)) if (g1 or g2) else 0.0,
        "x_star": x_star0 + nat["dx_arcmin"] * RAD_PER_ARCMIN,
        "y_star": y_star0 + nat["dy_arcmin"] * RAD_PER_ARCMIN,
    }


def natural_from_beam(b, x_star0: float, y_star0: float) -> dict:
    eta = math.log(b.r)
    return {
        "dx_arcmin": (b.x_star - x_star0) / RAD_PER_ARCMIN,
        "dy_arcmin": (b.y_star - y_star0) / RAD_PER_ARCMIN,
        "log_sigma": math.log(b.sigma_arcmin),
        "g1": eta * math.cos(2 * math.radians(b.eps_deg)),
        "g2": eta * math.sin(2 * math.radians(b.eps_deg)),
    }


def _transit_data(ds, workdir: Path, noise_scale: float):
    from beaminfer.formats.tod import load_transit, write_tod

    path = write_tod(ds, workdir / "tod.nc", force=True)
    td = load_transit(path)
    if noise_scale != 1.0:
        td = dataclasses.replace(td, sigma_mk=td.sigma_mk * noise_scale)
    return td


def _prior_model(cfg, sc, td):
    from beaminfer.infer.models import BeamModel

    return BeamModel(cfg.model, [td], priors=sc.priors)


_PRIORS: dict[tuple, object] = {}


def _beam_prior(cfg: EnsembleConfig, workdir: Path):
    """The prior of the model for a design-beam transit (its beam part is data-independent)."""
    from beaminfer.simulate.run import simulate_transit

    key = (hashlib.sha256(cfg.scenario_toml.encode()).hexdigest(), cfg.model)
    if key not in _PRIORS:
        sc, geom, planet, number, ring_ids = _setup(cfg)
        ds = simulate_transit(sc, geom, planet, number, ring_ids, 0)
        _PRIORS[key] = _prior_model(cfg, sc, _transit_data(ds, workdir, 1.0)).prior
    return _PRIORS[key]


def simulate_one(cfg: EnsembleConfig, index: int, workdir: Path):
    """Simulate simulation ``index``: returns (truth dict, TransitData)."""
    from beaminfer.config.scenario import with_overrides
    from beaminfer.simulate.run import simulate_transit

    sc, geom, planet, number, ring_ids = _setup(cfg)
    x0, y0 = sc.beam.x_star, sc.beam.y_star
    rng = np.random.default_rng([cfg.seed, index, 7])
    z = {k: float(rng.standard_normal()) for k in param_names(cfg.model)}
    sim_seed = int(np.random.default_rng([cfg.seed, index, 11]).integers(2**31))
    if cfg.mode == "sbc":
        # the beam part of the prior depends only on the priors and the nominal centroid
        spec = _beam_prior(cfg, workdir)
        nat = {k: spec.mean[k] + spec.sd[k] * z[k] for k in param_names(cfg.model)[:-1]}
        beam = beam_from_natural(nat, x0, y0)
        if cfg.model == "circular":
            beam["r"], beam["eps_deg"] = 1.0, 0.0
        sim_sc = with_overrides(sc, beam=beam)
    else:
        sim_sc = sc
    ds = simulate_transit(sim_sc, geom, planet, number, ring_ids, sim_seed)
    ds.attrs["x_star_nominal"], ds.attrs["y_star_nominal"] = x0, y0
    td = _transit_data(ds, workdir, 1.0)
    spec = _prior_model(cfg, sc, td).prior
    truth = natural_from_beam(sim_sc.beam, x0, y0)
    if cfg.mode == "sbc":
        log_rk = float(spec.mean["log_r_k"][0] + spec.sd["log_r_k"] * z["log_r_k"])
        scale = math.exp(log_rk) / float(ds.attrs["true_r_k_mk"])
        ds["signal_mk"] = ds["signal_mk"] * scale
        ds["total_mk"] = ds["signal_mk"] + ds["noise_mk"]
        ds.attrs["true_r_k_mk"] = math.exp(log_rk)
        ds.attrs["t_b_k"] = float(ds.attrs["t_b_k"]) * scale
    truth["log_r_k"] = math.log(float(ds.attrs["true_r_k_mk"]))
    td = _transit_data(ds, workdir, cfg.noise_scale_in_likelihood)
    truth = {k: truth[k] for k in param_names(cfg.model)}
    return truth, td, sim_seed


def rank_statistics(draws: np.ndarray, truth: float, n_ranks: int) -> dict:
    """Rank of ``truth`` among ``n_ranks`` evenly thinned draws, and interval membership.

    ``draws`` is (chain, draw). The rank is the number of thinned draws below the
    truth (0..L, uniform for a calibrated posterior); ``u`` is the fraction of all
    draws below it, and the truth lies in the central p interval when
    |u - 1/2| <= p/2.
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


def run_simulation(cfg: EnsembleConfig, index: int) -> dict:
    """Simulate, fit and sample simulation ``index``; a result dict, never an exception.

    A sampler that does not meet the convergence bar is recorded with
    ``converged = False``; a simulation that fails outright (MAP diverged, no
    samples) is recorded with ``status = "failed"`` and the error.
    """
    import arviz as az

    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.infer.products import enable_compile_cache
    from beaminfer.infer.sample import run_nuts, summarize, to_inference_data

    enable_compile_cache()
    t0 = time.perf_counter()
    rec = {"index": int(index), "config_digest": cfg.digest()}
    try:
        with tempfile.TemporaryDirectory(prefix="beaminfer-validate-") as tmp:
            truth, td, sim_seed = simulate_one(cfg, index, Path(tmp))
            sc = _setup(cfg)[0]
            model = BeamModel(cfg.model, [td], priors=sc.priors)
            fit = fit_map(model)
            mcmc, info = run_nuts(
                model,
                chains=cfg.chains,
                draws=cfg.draws,
                warmup=cfg.warmup,
                seed=int(np.random.default_rng([cfg.seed, index, 13]).integers(2**31)),
                progress=False,
                map_result=fit,
            )
            idata = to_inference_data(model, mcmc, info)
        _, diag = summarize(idata)
        post = idata.posterior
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
        ok = (
            np.isfinite(r_hat)
            and r_hat <= cfg.r_hat_max
            and ess >= cfg.ess_min
            and diag["divergences"] == 0
        )
        rec.update(
            status="ok",
            converged=bool(ok),
            max_r_hat=float(r_hat),
            min_ess=float(ess),
            divergences=int(diag["divergences"]),
            sim_seed=sim_seed,
            n_samples=int(td.n),
            chi2_dof_map=float(fit["chi2_dof"]),
            params=params,
        )
    except (BeamInferError, np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
        rec.update(status="failed", converged=False, error=f"{type(exc).__name__}: {exc}")
    rec["wall_s"] = time.perf_counter() - t0
    return rec


# -- the ensemble on Dask --------------------------------------------------------------------
def result_path(out_dir: Path, index: int) -> Path:
    return Path(out_dir) / "sims" / f"sim_{index:05d}.json"


def _check_out_dir(cfg: EnsembleConfig, out_dir: Path, force: bool) -> None:
    import json

    from beaminfer.formats.files import write_json_atomic

    marker = out_dir / "ensemble.json"
    if marker.exists():
        old = json.loads(marker.read_text())
        if old.get("digest") != cfg.digest() and not force:
            raise BeamInferError(
                f"{out_dir} holds another ensemble (config digest {old.get('digest')}, this one "
                f"{cfg.digest()}); use another --out or --force to start over"
            )
        if old.get("digest") != cfg.digest():
            for p in (out_dir / "sims").glob("sim_*.json"):
                p.unlink()
    write_json_atomic(marker, {"digest": cfg.digest(), "config": cfg.to_dict()})


def finished(cfg: EnsembleConfig, out_dir: Path) -> dict[int, dict]:
    """Results already on disk for this configuration, by index."""
    import json

    out = {}
    for i in range(cfg.n_sims):
        p = result_path(out_dir, i)
        if p.exists():
            try:
                rec = json.loads(p.read_text())
            except json.JSONDecodeError:  # pragma: no cover - writes are atomic
                continue
            if rec.get("config_digest") == cfg.digest():
                out[i] = rec
    return out


def run_ensemble(
    cfg: EnsembleConfig,
    out_dir,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    force: bool = False,
    retries: int = 2,
) -> list[dict]:
    """Run (or finish) the ensemble in ``out_dir``; returns every simulation's result.

    Without ``scheduler`` a ``dask.distributed.LocalCluster`` of single-threaded
    worker processes, one per core (or ``n_workers``), is started and closed;
    with a ``tcp://host:port`` address that cluster is used. Each result is
    written atomically to ``out_dir/sims/sim_NNNNN.json`` as soon as it arrives,
    by this process (workers need no shared file system); a rerun submits only
    the missing ones. A task whose worker dies is rescheduled by Dask, and one
    that raises is retried ``retries`` times.
    """
    import os

    from distributed import Client, LocalCluster, as_completed
    from tqdm.auto import tqdm

    from beaminfer.formats.files import write_json_atomic

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _check_out_dir(cfg, out_dir, force)
    done = finished(cfg, out_dir)
    todo = [i for i in range(cfg.n_sims) if i not in done]
    if todo:
        cluster = None
        if scheduler is None:
            n = n_workers or min(len(todo), os.cpu_count() or 1)
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                env={"OMP_NUM_THREADS": "1", "XLA_FLAGS": os.environ.get("XLA_FLAGS", "")},
            )
        try:
            client = Client(cluster if cluster is not None else scheduler, timeout="30s")
        except OSError as exc:
            if cluster is not None:
                cluster.close()
            raise BeamInferError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from exc
        try:
            futures = [
                client.submit(
                    run_simulation,
                    cfg,
                    i,
                    key=f"beaminfer-sim-{cfg.digest()}-{i}",
                    pure=False,
                    retries=retries,
                )
                for i in todo
            ]
            bar = tqdm(
                total=cfg.n_sims, initial=len(done), desc="simulations", disable=not progress
            )
            lost = []
            for fut in as_completed(futures):
                try:
                    rec = fut.result()
                except Exception as exc:  # KilledWorker after repeated deaths, or a bug
                    lost.append(f"{fut.key}: {type(exc).__name__}: {exc}")
                    continue
                write_json_atomic(result_path(out_dir, rec["index"]), rec)
                done[rec["index"]] = rec
                bar.update(1)
            bar.close()
            if lost:
                raise BeamInferError(
                    f"{len(lost)} simulation(s) lost (the others are saved in {out_dir}; "
                    f"rerun to retry them); first: {lost[0]}"
                )
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return [done[i] for i in range(cfg.n_sims)]
