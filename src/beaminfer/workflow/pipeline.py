"""``beaminfer run``: simulate -> fit -> sample -> budget -> posterior predictive -> report.

Every product is written atomically. A run directory is self-describing:
``manifest.json`` lists each file, the step that made it and its SHA-256, and
records for each step its settings and the checksums of its inputs. On a rerun
without ``force`` a step whose record matches (same settings, same input
checksums, outputs present with the recorded checksums) is skipped
("resuming: ..."); any other step is redone, and so is everything after it.
"""

from __future__ import annotations

import datetime
import json
import platform
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.errors import BeamInferError, OutputExistsError
from beaminfer.formats.files import (
    refuse_existing,
    sha256_file,
    write_json_atomic,
    write_text_atomic,
)

DEFAULT_SCENARIO = Path(__file__).resolve().parents[3] / "models" / "paper_jupiter1_elliptical.toml"
MANIFEST = "manifest.json"
PPC_DRAWS = 200


def sample_paths(out_dir, stem: str) -> dict[str, Path]:
    """Output paths of the sample step (names as ``beaminfer sample`` writes them)."""
    d = Path(out_dir)
    return {
        "posterior": d / f"posterior_{stem}.nc",
        "summary": d / f"summary_{stem}.csv",
        "summary_json": d / f"summary_{stem}.json",
        "fit": d / f"fit_{stem}.json",
        "fisher": d / f"fisher_{stem}.json",
    }


def sample_products(
    tods,
    kind: str,
    out_dir,
    *,
    stem: str | None = None,
    pointing: bool = False,
    smearing: bool = False,
    scenario: str | None = None,
    chains: int = 4,
    draws: int = 1000,
    warmup: int = 500,
    seed: int = 0,
    progress: bool = True,
    force: bool = False,
    verbose: bool = True,
) -> dict[str, Path]:
    """MAP fit, NUTS posterior, ArviZ summary and Fisher bounds of TOD files, written to disk.

    Returns the paths keyed ``posterior``, ``summary``, ``summary_json``, ``fit``, ``fisher``.
    """
    from beaminfer.infer.fisher import fisher_bounds
    from beaminfer.infer.fit import fit_map, format_table, truth_from_attrs
    from beaminfer.infer.products import (
        build_model,
        enable_compile_cache,
        inputs_record,
        write_fit,
        write_posterior,
        write_summary,
    )
    from beaminfer.infer.sample import converged, run_nuts, summarize, to_inference_data

    for name, val, lo in (
        ("--chains", chains, 1),
        ("--draws", draws, 10),
        ("--warmup", warmup, 10),
        ("--seed", seed, 0),
    ):
        if val < lo:
            raise BeamInferError(f"{name} must be >= {lo}, got {val}")
    stem = stem or f"{kind}{'_pointing' if pointing else ''}{'_smearing' if smearing else ''}"
    paths = sample_paths(out_dir, stem)
    refuse_existing(paths.values(), force)
    enable_compile_cache()
    model = build_model(tods, kind, pointing=pointing, smearing=smearing, scenario=scenario)
    fit = fit_map(model)
    table = format_table(fit, truth_from_attrs(model))
    mcmc, info = run_nuts(
        model,
        chains=chains,
        draws=draws,
        warmup=warmup,
        seed=seed,
        progress=progress,
        map_result=fit,
    )
    idata = to_inference_data(model, mcmc, info)
    df, diag = summarize(idata)
    fisher = fisher_bounds(model, fit["_vec"])
    if verbose:
        print(table)
        print(df[["mean", "sd", "hdi_3%", "hdi_97%", "r_hat", "ess_bulk", "ess_tail"]].to_string())
        print(
            f"divergences: {diag['divergences']}   converged (R-hat <= 1.01, ESS >= 400, "
            f"no divergence): {converged(diag)}"
        )
        print("NUTS time: " + ", ".join(f"{k} {v:.1f}" for k, v in info["timing"].items()))
    write_posterior(idata, paths["posterior"], force=True)
    write_summary(df, diag, model, info, paths["summary"], paths["summary_json"], force=True)
    write_fit(fit, model, paths["fit"], table, force=True)
    write_json_atomic(
        paths["fisher"],
        {
            "beaminfer_version": __version__,
            "model": model.kind,
            "pointing": model.pointing,
            "at": "MAP",
            "inputs": inputs_record(model),
            "reported": fisher["reported"],
            "natural": fisher["natural"],
        },
        force=True,
    )
    return paths


# -- posterior predictive check ----------------------------------------------------------------


def posterior_vectors(model, posterior, n: int, seed: int) -> np.ndarray:
    """``n`` natural parameter vectors drawn (without replacement) from an ArviZ posterior."""
    names = [name for name, _ in model.layout()]
    missing = [k for k in names if k not in posterior]
    if missing:
        raise BeamInferError(f"posterior lacks the natural parameters {missing}")
    flat = {}
    for k in names:
        a = np.asarray(posterior[k].values)
        flat[k] = a.reshape(a.shape[0] * a.shape[1], -1)
    total = next(iter(flat.values())).shape[0]
    rng = np.random.default_rng([seed, 7])
    idx = np.sort(rng.choice(total, size=min(n, total), replace=False))
    return np.concatenate([flat[k][idx] for k in names], axis=1)


def ppc(model, posterior, *, n: int = PPC_DRAWS, seed: int = 0) -> dict:
    """Discrepancy posterior predictive check with chi2 (Gelman, Meng & Stern 1996).

    For each posterior draw theta_s: chi2_obs = sum((d - m(theta_s))^2 / sigma^2) and
    chi2_rep = the same for replicated data y = m(theta_s) + N(0, sigma^2);
    p = P(chi2_rep >= chi2_obs).
    """
    import jax
    import jax.numpy as jnp

    vecs = posterior_vectors(model, posterior, n, seed)
    sigmas = [a["sigma"] for a in model.arrays]
    obs = [np.asarray(a["obs"]) for a in model.arrays]
    signal = jax.jit(jax.vmap(model.model_signal))
    rng = np.random.default_rng([seed, 11])
    chi2_obs = np.zeros(len(vecs))
    chi2_rep = np.zeros(len(vecs))
    for start in range(0, len(vecs), 50):
        mods = signal(jnp.asarray(vecs[start : start + 50]))
        for m, d, s in zip(mods, obs, sigmas, strict=True):
            m = np.asarray(m)
            rep = m + rng.normal(0.0, s, m.shape)
            chi2_obs[start : start + len(m)] += np.sum((d - m) ** 2, axis=1) / s**2
            chi2_rep[start : start + len(m)] += np.sum((rep - m) ** 2, axis=1) / s**2
    return {
        "beaminfer_version": __version__,
        "statistic": "chi2 = sum((data - model(theta))^2 / sigma^2), theta a posterior draw",
        "n_draws": len(vecs),
        "n_data": int(model.n_data),
        "seed": seed,
        "p_value": float(np.mean(chi2_rep >= chi2_obs)),
        "chi2_obs_mean": float(chi2_obs.mean()),
        "chi2_rep_mean": float(chi2_rep.mean()),
        "chi2_obs": chi2_obs.tolist(),
        "chi2_rep": chi2_rep.tolist(),
    }


# -- the run -------------------------------------------------------------------------------------


@dataclass
class RunSettings:
    """What ``beaminfer run`` was asked to do (recorded in the manifest)."""

    scenario: str
    model: str = "elliptical"
    pointing: bool = False
    smearing: bool = False
    chains: int = 4
    draws: int = 1000
    warmup: int = 500
    seed: int = 0
    sim_seed: int | None = None

    @property
    def stem(self) -> str:
        p, s = "_pointing" if self.pointing else "", "_smearing" if self.smearing else ""
        return f"{self.model}{p}{s}"


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


class RunDir:
    """A run directory and its manifest: step records, file checksums, resume decisions."""

    def __init__(self, path, *, force: bool):
        self.path = Path(path)
        self.force = force
        self.manifest_path = self.path / MANIFEST
        self.manifest = {"steps": {}}
        if self.manifest_path.exists():
            try:
                self.manifest = json.loads(self.manifest_path.read_text())
            except json.JSONDecodeError as exc:
                raise BeamInferError(
                    f"{self.manifest_path}: not a valid manifest ({exc}); use --force"
                ) from exc
        elif self.path.exists() and any(self.path.iterdir()) and not force:
            raise OutputExistsError(
                f"{self.path} is not empty and holds no {MANIFEST}: not a beaminfer run "
                "directory (use --force to write into it anyway)"
            )
        self.path.mkdir(parents=True, exist_ok=True)
        for part in sorted(self.path.glob(".*.part")):
            print(f"removing a temporary file left by a killed run: {part.name}")
            part.unlink()
        self.redo = force
        self.interrupt: _Interrupt | None = None

    def rel(self, p) -> str:
        return str(Path(p).resolve().relative_to(self.path.resolve()))

    def up_to_date(self, step: str, params: dict, inputs: list) -> bool:
        """Whether ``step`` may be skipped; once a step is redone, all later ones are too."""
        if self.redo:
            return False
        rec = self.manifest.get("steps", {}).get(step)
        why = None
        if rec is None:
            why = "not done yet" if self.manifest_path.exists() else None
        elif rec.get("params") != params:
            why = "its settings changed"
        elif rec.get("inputs") != {self.rel(p): sha256_file(p) for p in inputs}:
            why = "its inputs changed"
        else:
            for name, sha in rec.get("outputs", {}).items():
                f = self.path / name
                if not f.exists() or sha256_file(f) != sha:
                    why = f"{name} is missing or changed"
                    break
        if rec is not None and why is None:
            print(f"resuming: {step} is up to date ({', '.join(rec['outputs'])}), skipped")
            return True
        if why:
            print(f"restarting from {step}: {why}")
        self.redo = True
        return False

    def record(self, step: str, params: dict, inputs: list, outputs: list, wall_s: float):
        if self.interrupt is not None:
            self.interrupt.check()
        self.manifest.setdefault("steps", {})[step] = {
            "params": params,
            "inputs": {self.rel(p): sha256_file(p) for p in inputs},
            "outputs": {self.rel(p): sha256_file(p) for p in outputs},
            "finished": _now(),
            "wall_s": wall_s,
        }
        self.write_manifest()

    def outputs(self, step: str) -> list[Path]:
        rec = self.manifest.get("steps", {}).get(step, {})
        return [self.path / k for k in rec.get("outputs", {})]

    def write_manifest(self, **extra) -> Path:
        self.manifest.update(extra)
        files = []
        for step, rec in self.manifest.get("steps", {}).items():
            for name, sha in rec.get("outputs", {}).items():
                f = self.path / name
                files.append(
                    {
                        "path": name,
                        "step": step,
                        "sha256": sha,
                        "bytes": f.stat().st_size if f.exists() else None,
                    }
                )
        self.manifest["files"] = files
        return write_json_atomic(self.manifest_path, self.manifest, force=True)


class _Interrupt:
    """SIGINT handler: raise KeyboardInterrupt and remember it, so that an interrupt a
    library swallows (one landing in a garbage-collector callback) still stops the run at
    the next step boundary, before that step is recorded as done."""

    def __init__(self):
        self.hit = False
        self.previous = None

    def __call__(self, signum, frame):
        self.hit = True
        raise KeyboardInterrupt

    def check(self) -> None:
        if self.hit:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self)
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        return False


def _step(n: int, total: int, name: str, what: str) -> None:
    print(f"[{n}/{total}] {name}: {what}", flush=True)


def run_pipeline(settings: RunSettings, out_dir, *, force: bool = False, progress: bool = True):
    """Run every step into ``out_dir``; returns the path of ``report.html``."""
    with _Interrupt() as interrupt:
        return _run(settings, out_dir, force, progress, interrupt)


def _run(settings, out_dir, force, progress, interrupt) -> Path:
    from beaminfer.config.scenario import load

    scenario_path = Path(settings.scenario)
    sc = load(scenario_path)
    planets = sorted(set(sc.targets.planets))
    if len(planets) != 1:
        raise BeamInferError(
            f"{scenario_path}: targets.planets = {planets}; beaminfer run fits one planet "
            "(run beaminfer simulate and beaminfer sample per planet instead)"
        )
    rd = RunDir(out_dir, force=force)
    rd.interrupt = interrupt
    t_start = time.perf_counter()
    total = 5
    sim_seed = sc.seed if settings.sim_seed is None else settings.sim_seed
    run_params = asdict(settings)
    rd.manifest.update(
        {
            "beaminfer_version": __version__,
            "created": rd.manifest.get("created", _now()),
            "updated": _now(),
            "command": " ".join(["beaminfer", *sys.argv[1:]]) if sys.argv else "beaminfer run",
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "scenario_name": sc.name,
            "scenario_description": sc.description,
            "scenario_source": str(scenario_path),
            "sim_seed": sim_seed,
            "sampler_seed": settings.seed,
            "settings": run_params,
        }
    )

    # 1. the scenario text, then simulate
    scen_copy = rd.path / "scenario.toml"
    _step(1, total, "simulate", f"{sc.name} (seed {sim_seed})")
    sim_params = {"scenario_sha256": _sha_text(sc.text), "seed": sim_seed}
    if not rd.up_to_date("simulate", sim_params, []):
        t0 = time.perf_counter()
        write_text_atomic(scen_copy, sc.text, force=True)
        from beaminfer.simulate.run import simulate

        tods = simulate(sc, rd.path, seed=sim_seed, force=True, progress=progress)
        rd.record("simulate", sim_params, [], [scen_copy, *tods], time.perf_counter() - t0)
    tods = [p for p in rd.outputs("simulate") if p.suffix == ".nc"]

    # 2. MAP fit, NUTS, Fisher
    _step(
        2,
        total,
        "fit + sample",
        f"{settings.model} model, NUTS {settings.chains} chains x "
        f"({settings.warmup} warmup + {settings.draws} draws), seed {settings.seed}",
    )
    samp_params = {
        k: run_params[k]
        for k in ("model", "pointing", "smearing", "chains", "draws", "warmup", "seed")
    }
    if not rd.up_to_date("sample", samp_params, tods):
        t0 = time.perf_counter()
        paths = sample_products(
            [str(p) for p in tods],
            settings.model,
            rd.path,
            stem=settings.stem,
            pointing=settings.pointing,
            smearing=settings.smearing,
            scenario=str(scen_copy),
            chains=settings.chains,
            draws=settings.draws,
            warmup=settings.warmup,
            seed=settings.seed,
            progress=progress,
            force=True,
        )
        rd.record("sample", samp_params, tods, list(paths.values()), time.perf_counter() - t0)
    sp = sample_paths(rd.path, settings.stem)

    # 3. brightness-temperature budget
    _step(3, total, "budget", "T_b and its error budget")
    bud_opts = dict(sc.extensions.get("budget") or {})
    # the budget assumes the sidelobe fraction the scenario simulated, unless [budget] says
    # otherwise (the paper scenarios have f_sl = 0: set beam.sidelobe_fraction to study 2-3 %)
    bud_opts.setdefault("sidelobe_fraction", sc.beam.sidelobe_fraction)
    bud_params = {"options": bud_opts}
    if not rd.up_to_date("budget", bud_params, [sp["posterior"], sp["fit"]]):
        t0 = time.perf_counter()
        outs = run_budget(sp["posterior"], rd.path, **bud_opts)
        rd.record(
            "budget", bud_params, [sp["posterior"], sp["fit"]], outs, time.perf_counter() - t0
        )

    # 4. posterior predictive check
    _step(4, total, "ppc", f"chi2 of replicated vs observed data, {PPC_DRAWS} draws")
    ppc_params = {"n_draws": PPC_DRAWS, "seed": settings.seed}
    ppc_path = rd.path / "ppc.json"
    if not rd.up_to_date("ppc", ppc_params, [sp["posterior"], *tods]):
        t0 = time.perf_counter()
        model, idata = load_run_model(rd.path, sp["posterior"])
        write_json_atomic(ppc_path, ppc(model, idata.posterior, seed=settings.seed), force=True)
        rd.record("ppc", ppc_params, [sp["posterior"], *tods], [ppc_path], time.perf_counter() - t0)

    # 5. report
    _step(5, total, "report", "report.html and PNG figures")
    inputs = [p for s in ("simulate", "sample", "budget", "ppc") for p in rd.outputs(s)]
    if not rd.up_to_date("report", {}, inputs):
        t0 = time.perf_counter()
        from beaminfer.report.html import build_report

        outs = build_report(rd.path, manifest=rd.manifest)
        rd.record("report", {}, inputs, outs, time.perf_counter() - t0)
    wall = time.perf_counter() - t_start
    interrupt.check()
    rd.write_manifest(last_run_wall_s=wall)
    print(f"done in {wall:.1f} s: {rd.path / 'report.html'}")
    return rd.path / "report.html"


def _sha_text(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()


def load_run_model(run_dir, posterior_path):
    """The BeamModel and InferenceData of a run directory's posterior (files from its attrs)."""
    import arviz as az

    from beaminfer.infer.products import build_model

    idata = az.from_netcdf(str(posterior_path), engine="h5netcdf")
    a = idata.posterior.attrs
    files = a["files"]
    files = [files] if isinstance(files, str) else list(files)
    # the TODs are named by the run; find them in run_dir if the directory moved
    tods = [str(Path(run_dir) / Path(f).name) if not Path(f).exists() else str(f) for f in files]
    scen = Path(run_dir) / "scenario.toml"
    model = build_model(
        tods,
        str(a["model"]),
        pointing=bool(int(a["pointing"])),
        smearing=bool(int(a["smearing"])),
        scenario=str(scen) if scen.exists() else None,
    )
    return model, idata


def run_budget(posterior_path, out_dir, **options) -> list[Path]:
    """T_b budget via :mod:`beaminfer.science.budget` (``options``: the scenario's [budget]
    table)."""
    from beaminfer.science.budget import budget_from_posteriors, write_budget

    result = budget_from_posteriors([str(posterior_path)], **options)
    return [Path(p) for p in write_budget(result, out_dir, force=True)]
