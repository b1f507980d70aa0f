"""One detector of a campaign: simulate its transits, fit them jointly, sample, summarise.

A detector's result is a pure function of the :class:`CampaignConfig` and the detector:
the noise seed and the sampler seed derive from ``(config.seed, crc32(name))``, so a
retried task (a killed worker) or a rerun reproduces it, whatever the other detectors.
Each detector's transits (every planet and transit number of the scenario's
``[targets]``) are fitted jointly: one beam, one r_k per transit
(:class:`~beaminfer.infer.models.BeamModel`). The result is a JSON-able dict holding the
truth, the posterior summary, the convergence verdict and thinned joint draws of sigma
and r_k for the channel's T_b budget.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.beams import registry
from beaminfer.beams.axes import axis_centred, axis_mean_deg
from beaminfer.config.focalplane import Detector, detector_digest
from beaminfer.config.focalplane import loads as load_focal_plane
from beaminfer.config.scenario import loads as load_scenario
from beaminfer.constants import ESS_MIN, R_HAT_MAX
from beaminfer.errors import BeamInferError
from beaminfer.formats.diagnostics import converged
from beaminfer.formats.tod import load_transit
from beaminfer.products.budget.draws import hermite_factors, sphere_factor
from beaminfer.runtime import enable_float64
from beaminfer.workflow.campaign.detector import PATCH_SIGMAS, channel_tb_k, detector_scenario
from beaminfer.workflow.campaign.engine import NutsSettings, fit_batch, sample_batch
from beaminfer.workflow.campaign.tods import NOMINAL_CENTRE, read_detector_tods, tod_hashes
from beaminfer.workflow.select import laplace_posterior, select_sequence

#: Reported parameters of every detector, in table order.
PARAMS = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")
#: Joint posterior draws kept per detector for the channel budget.
KEPT_DRAWS = 1000
#: The noise models a campaign takes (``--noise``): white simulates and fits white noise
#: only; auto and correlated simulate each detector's 1/f noise and fit it with the
#: correlated likelihood (auto: where f_knee > 0). With imported TODs only the fit's.
NOISE_CHOICES = ("auto", "white", "correlated")

__all__ = ["NOMINAL_CENTRE", "CampaignConfig", "DetectorRunner", "summarise"]


@dataclass(frozen=True)
class CampaignConfig:
    """Everything that fixes a campaign's results: the plane, the scenario, the settings.

    Parameters
    ----------
    focal_plane_toml, scenario_toml : str
        The texts of the focal-plane and scenario files.
    detectors : tuple of str
        Detector (or channel) names to run; empty: all.
    nuts : NutsSettings
        Every detector's NUTS settings.
    model : str
        The beam model: a kind of :func:`beaminfer.beams.registry.choices` (elliptical,
        circular, ``hermite<n>``, ``hermite<n>w``), or ``"auto"``: per detector, the
        sequence of :mod:`beaminfer.workflow.select` (elliptical, hermite3, ... up to
        ``order_cap``) compared by PSIS-LOO on the Laplace approximation of each
        candidate's MAP fit (:func:`~beaminfer.workflow.select.laplace_posterior`), then
        NUTS on the kind kept (:func:`select_detector_model`).
    seed : int
        Campaign seed.
    patch_sigmas : float
        Patch half-width in major-axis beam sigmas.
    noise : {"auto", "white", "correlated"}
        The noise model (:data:`NOISE_CHOICES`).
    tod_dir : str
        A folder of imported TODs, ``tod_dir/NAME/<planet>_<n>.nc``
        (:mod:`beaminfer.workflow.campaign.tods`); empty: simulate them.
    order_cap : int
        ``model = "auto"``: the highest Gauss-Hermite order tried.
    """

    focal_plane_toml: str
    scenario_toml: str
    detectors: tuple = ()
    nuts: NutsSettings = field(default_factory=NutsSettings)
    model: str = "elliptical"
    seed: int = 0
    patch_sigmas: float = PATCH_SIGMAS
    noise: str = "auto"
    tod_dir: str = ""
    order_cap: int = registry.MAX_ORDER

    def __post_init__(self):
        if self.model not in registry.choices(auto=True):
            raise BeamInferError(
                f"model must be one of {registry.describe_kinds()} or auto, got {self.model!r}"
            )
        if not registry.MIN_ORDER <= self.order_cap <= registry.MAX_ORDER:
            raise BeamInferError(
                f"order_cap must lie in [{registry.MIN_ORDER}, {registry.MAX_ORDER}], "
                f"got {self.order_cap}"
            )
        if self.noise not in NOISE_CHOICES:
            raise BeamInferError(f"noise must be one of {', '.join(NOISE_CHOICES)}: {self.noise!r}")
        if self.tod_dir and not Path(self.tod_dir).is_dir():
            raise BeamInferError(f"TOD folder not found: {self.tod_dir}")
        for key in ("chains", "draws", "warmup"):
            if getattr(self.nuts, key) < (1 if key == "chains" else 10):
                raise BeamInferError(f"{key} too small: {getattr(self.nuts, key)}")
        if self.seed < 0:
            raise BeamInferError(f"seed must be >= 0, got {self.seed}")

    @property
    def focal_plane(self):
        """The parsed focal plane, restricted to :attr:`detectors`."""
        return load_focal_plane(self.focal_plane_toml, "<focal plane>").select(self.detectors)

    @property
    def scenario(self):
        """The parsed campaign scenario."""
        return load_scenario(self.scenario_toml, "<campaign scenario>")

    def settings(self) -> dict:
        """The settings that enter every detector's input hash."""
        return {
            "scenario_sha256": hashlib.sha256(self.scenario_toml.encode()).hexdigest(),
            "nuts": self.nuts.to_dict(),
            "model": self.model,
            "seed": self.seed,
            "patch_sigmas": self.patch_sigmas,
            "noise": self.noise,
            "tods": "imported" if self.tod_dir else "simulated",
            **({"order_cap": self.order_cap} if self.model == registry.AUTO else {}),
        }

    def input_hash(self, det: Detector) -> str:
        """SHA-256 of one detector's inputs: a rerun skips a result carrying the same."""
        rec = {"detector": detector_digest(det), **self.settings()}
        if self.tod_dir:
            rec["tods_sha256"] = tod_hashes(self.tod_dir, det.name, self.scenario)
        return hashlib.sha256(json.dumps(rec, sort_keys=True).encode()).hexdigest()

    def detector_seed(self, name: str, stream: int) -> int:
        """A seed for ``name`` (stream 0: noise, 1: sampler), independent of the others."""
        return int(
            np.random.default_rng([self.seed, zlib.crc32(name.encode()), stream]).integers(2**31)
        )


def _pass_record(attrs) -> dict:
    """A precessing-law transit's pass count and crossing angles (deg), else nothing."""
    if "n_passes" not in attrs:
        return {}
    ang = np.atleast_1d(np.asarray(attrs["crossing_angles_deg"], dtype=float))
    return {"n_passes": int(attrs["n_passes"]), "crossing_angles_deg": [float(v) for v in ang]}


def _thin(x: np.ndarray, n: int) -> np.ndarray:
    idx = np.round(np.linspace(0, x.shape[0] - 1, min(n, x.shape[0]))).astype(int)
    return x[idx]


def _param_stats(x: np.ndarray, truth: float, axial: bool = False) -> dict:
    """Mean, sd, R-hat, ESS and z = (mean - truth)/sd of (chain, draw) draws."""
    import arviz as az

    if axial:
        centre = axis_mean_deg(x)
        x = axis_centred(x, centre)
        truth = float(axis_centred(np.asarray(truth), centre))
    mean, sd = float(np.mean(x)), float(np.std(x, ddof=1))
    return {
        "truth": float(truth),
        "mean": mean,
        "sd": sd,
        "z": (mean - truth) / sd if sd > 0 else math.inf,
        "r_hat": float(az.rhat(x)),
        "ess_bulk": float(az.ess(x, method="bulk")),
        "ess_tail": float(az.ess(x, method="tail")),
    }


class DetectorRunner:
    """Runs the detectors of one campaign, keeping the mission geometry and the programs.

    One runner lives in each Dask worker (:mod:`beaminfer.workflow.campaign.run`) or in the
    calling process. It pickles without its state.

    Parameters
    ----------
    cfg : CampaignConfig
        The campaign.
    """

    def __init__(self, cfg: CampaignConfig):
        self.cfg = cfg
        self._sc = None
        self._geometry = None
        self._detectors = None
        self._program_cache = None

    def __getstate__(self):
        return {"cfg": self.cfg}

    def __setstate__(self, state):
        self.__init__(state["cfg"])

    @property
    def detectors(self) -> dict[str, Detector]:
        """The campaign's detectors by name."""
        if self._detectors is None:
            self._detectors = {d.name: d for d in self.cfg.focal_plane.detectors}
        return self._detectors

    def geometry(self, sc):
        """The mission geometry, built once (every detector shares mission and scan law)."""
        if self._geometry is None:
            from beaminfer.simulate.mission import build_geometry

            self._geometry = build_geometry(sc)
        return self._geometry

    def scenario(self, det: Detector):
        """The detector's scenario (1/f noise simulated unless the campaign's is white)."""
        base = self._sc = self._sc or self.cfg.scenario
        return detector_scenario(
            base, det, patch_sigmas=self.cfg.patch_sigmas, one_over_f=self.cfg.noise != "white"
        )

    def transits(self, det: Detector) -> tuple:
        """The detector's scenario and its transits' TODs: read if imported, else simulated."""
        if self.cfg.tod_dir:
            sc = self.scenario(det)
            return sc, read_detector_tods(self.cfg.tod_dir, det, sc)
        return self.simulate(det)

    def simulate(self, det: Detector) -> tuple:
        """The detector's scenario and its transits' TOD Datasets (in memory)."""
        from beaminfer.simulate.run import planet_transits, simulate_transit

        sc = self.scenario(det)
        base = self._sc
        geom = self.geometry(sc)
        seed = self.cfg.detector_seed(det.name, 0)
        out = []
        for planet in sc.targets.planets:
            found = planet_transits(sc, geom, planet)
            for k in sc.targets.transits:
                if k > len(found):
                    raise BeamInferError(
                        f"{det.name}: {planet} has only {len(found)} transit(s), {k} asked for"
                    )
                ds = simulate_transit(sc, geom, planet, k, found[k - 1], seed)
                ds.attrs.update(
                    x_star_nominal=NOMINAL_CENTRE[0],
                    y_star_nominal=NOMINAL_CENTRE[1],
                    radiometer=det.name,
                    channel=det.channel,
                    frequency_ghz=det.frequency_ghz,
                    t_b_source=channel_tb_k(base, planet, det.frequency_ghz)[1],
                )
                out.append(ds)
        return sc, out

    def run(self, names) -> list[dict]:
        """Simulate, fit and sample detectors ``names``; one result dict each, never raising.

        Parameters
        ----------
        names : sequence of str
            Detector names of the campaign.

        Returns
        -------
        list of dict
            JSON-able results, in the order of ``names``.
        """
        enable_float64()  # a Dask worker does not go through the command entry point
        if self._program_cache is None:
            from beaminfer.infer.products import enable_compile_cache

            self._program_cache = enable_compile_cache()
        from beaminfer.infer.models import BeamModel

        recs, built = {}, []
        for name in names:
            det = self.detectors[name]
            t0 = time.perf_counter()
            rec = {
                "name": name,
                "channel": det.channel,
                "frequency_ghz": det.frequency_ghz,
                "input_hash": self.cfg.input_hash(det),
                "x_star_nominal": det.centre[0],
                "y_star_nominal": det.centre[1],
            }
            recs[name] = rec
            try:
                sc, datasets = self.transits(det)
                transits = [load_transit(ds) for ds in datasets]
                rec["timing_s"] = {"simulate": time.perf_counter() - t0}
                if self.cfg.model == registry.AUTO:
                    t_sel = time.perf_counter()
                    kind, rec["selection"] = select_detector_model(
                        transits, sc.priors, self.cfg.noise, self.cfg.order_cap
                    )
                    rec["timing_s"]["select"] = time.perf_counter() - t_sel
                else:
                    kind = self.cfg.model
                model = BeamModel(kind, transits, priors=sc.priors, noise=self.cfg.noise)
                rec["noise"] = model.noise
                built.append((name, sc, model))
            except (BeamInferError, np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
                rec.update(status="failed", converged=False, error=f"{type(exc).__name__}: {exc}")
                rec["wall_s"] = time.perf_counter() - t0
        ready = []
        if built:
            t_map = time.perf_counter()
            try:
                fits = fit_batch([b[2] for b in built], self._program_cache)
            except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
                fits = [exc] * len(built)
            share = (time.perf_counter() - t_map) / len(built)
            for (name, sc, model), fit in zip(built, fits, strict=True):
                rec = recs[name]
                rec["timing_s"]["map"] = share
                if isinstance(fit, Exception):
                    rec.update(
                        status="failed", converged=False, error=f"{type(fit).__name__}: {fit}"
                    )
                    rec["wall_s"] = sum(rec["timing_s"].values())
                else:
                    ready.append((name, sc, model, fit, None))
        if ready:
            seeds = [self.cfg.detector_seed(name, 1) for name, *_ in ready]
            t_nuts = time.perf_counter()
            try:
                outs = sample_batch(
                    [r[2] for r in ready],
                    [r[3] for r in ready],
                    seeds,
                    self.cfg.nuts,
                    self._program_cache,
                )
            except (BeamInferError, FloatingPointError, ValueError) as exc:
                outs = [exc] * len(ready)
            share = (time.perf_counter() - t_nuts) / len(ready)
            for (name, sc, model, fit, _), out in zip(ready, outs, strict=True):
                rec = recs[name]
                rec["timing_s"]["nuts"] = share
                if isinstance(out, Exception):
                    rec.update(
                        status="failed", converged=False, error=f"{type(out).__name__}: {out}"
                    )
                else:
                    rec.update(summarise(model, fit, out[0], sc))
                    rec["nuts_batch_size"] = int(out[1].get("batch_size", 1))
                    rec["likelihood"] = out[1]["likelihood"]
                    rec["map_likelihood"] = fit.get("map_likelihood", "")
                rec["wall_s"] = sum(rec["timing_s"].values())
        return [recs[n] for n in names]


def select_detector_model(transits, priors, noise: str, cap: int) -> tuple[str, dict]:
    """``--model auto`` for one detector: the kind PSIS-LOO keeps, and how it was chosen.

    The candidates of :func:`beaminfer.workflow.select.candidates` (elliptical, hermite3,
    ... ``hermite<cap>``) are fitted (MAP) one by one and compared by PSIS-LOO (leave one
    ring, here one pass, out) on the Laplace approximation of each fit, with the stopping
    rule and the choice of :func:`beaminfer.workflow.select.select_sequence`. ``beaminfer
    run --model auto`` samples every candidate with NUTS instead; a campaign samples only
    the kind kept.

    Parameters
    ----------
    transits : list of Transit
        The detector's transits.
    priors : Priors
        Its priors.
    noise : str
        The campaign's noise model.
    cap : int
        The highest Gauss-Hermite order tried.

    Returns
    -------
    tuple
        ``(kind, record)``: record has the candidates fitted, each one's MAP chi2/DOF, the
        kept kind, the stopping reason and ``approximation = "laplace"``.
    """
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel

    chi2 = {}

    def posterior_of(kind):
        model = BeamModel(kind, transits, priors=priors, noise=noise)
        fit = fit_map(model)
        chi2[kind] = float(fit["chi2_dof"])
        return laplace_posterior(model, fit)

    sel = select_sequence(posterior_of, cap=cap)
    return sel.selected, {
        "selected": sel.selected,
        "fitted": list(sel.fitted),
        "chi2_dof_map": chi2,
        "stop": sel.stop,
        "approximation": "laplace",
    }


def _shape_stats(model, post: dict, sc) -> dict:
    """Posterior stats of a Gauss-Hermite model's series and wing parameters.

    The truth of every series coefficient is 0 when the simulated beam is Gaussian, else
    unknown (NaN, no z); the wing parameters' truth is unknown.
    """
    gaussian = sc.beam.kind == "gaussian"
    out = {}
    for name in model.beam_names:
        if name.startswith("wing") or (name.startswith("a") and name[1:].isdigit()):
            truth = 0.0 if gaussian and name.startswith("a") else math.nan
            out[name] = _param_stats(np.asarray(post[name]), truth)
    return out


def summarise(model, fit: dict, draws, sc) -> dict:
    """The result fields of one sampled detector: truth, posterior, verdict, kept draws.

    Parameters
    ----------
    model : BeamModel
        The detector's model.
    fit : dict
        Its MAP fit.
    draws : NutsDraws
        Its NUTS draws.
    sc : Scenario
        The detector's scenario (the simulated truth).

    Returns
    -------
    dict
        JSON-able.
    """
    from beaminfer.infer.sample import posterior_draws

    post = posterior_draws(model, draws)
    b, first = sc.beam, model.transits[0].attrs
    # a simulated TOD's own truth (an imported one's: the simulator's); else the plane's
    truth = {
        n: float(first.get(f"true_{n}", getattr(b, n)))
        for n in ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")
    }
    names = PARAMS if "g1" in model.beam_names else ("sigma_arcmin", "x_star", "y_star")
    params = {n: _param_stats(np.asarray(post[n]), truth[n], n == "eps_deg") for n in names}
    shape_params = _shape_stats(model, post, sc)
    transits = []
    for k, t in enumerate(model.transits):
        a = t.attrs
        st = _param_stats(np.asarray(post["r_k_mk"])[..., k], float(a.get("true_r_k_mk", math.nan)))
        transits.append(
            {
                "event": str(a.get("event", t.event)),
                "planet": t.planet,
                "t_b_k": float(a.get("t_b_k", sc.targets.brightness_k(t.planet))),
                "t_b_source": str(a.get("t_b_source", "")),
                "mean_distance_km": t.mean_distance_km,
                "sub_latitude_deg": float(a.get("sub_latitude_deg", math.nan)),
                "n_samples": int(t.n),
                "r_k_mk": st,
                **_pass_record(a),
            }
        )
    every = list(params.values()) + list(shape_params.values()) + [t["r_k_mk"] for t in transits]
    diag = {
        "max_r_hat": max(p["r_hat"] for p in every),
        "min_ess_bulk": min(p["ess_bulk"] for p in every),
        "min_ess_tail": min(p["ess_tail"] for p in every),
        "divergences": int(np.asarray(draws.stats["diverging"]).sum()),
    }
    n = post["sigma_arcmin"].size
    flat = {k: np.asarray(post[k]).reshape(n, *np.shape(post[k])[2:]) for k in post}
    keep = {k: _thin(flat[k], KEPT_DRAWS) for k in ("sigma_arcmin", "r_k_mk", *names)}
    order = registry.order_of(model.kind)
    extra = {}
    if order:  # the series' solid angle: quadrature of each kept draw's beam on the sphere
        series = {
            k: _thin(flat[k], KEPT_DRAWS)
            for k in ("sigma_arcmin", "g1", "g2", "x_star", "y_star", *shape_params)
        }
        factor, plane = hermite_factors(series, order)
        extra["plane_factor"] = np.asarray(plane).tolist()
    else:
        shape = {k: keep[k] for k in ("x_star", "y_star", "r", "eps_deg") if k in keep}
        factor = sphere_factor(keep["sigma_arcmin"], **shape)
    return {
        "status": "ok",
        "model": model.kind,
        "disc": str(model.transits[0].attrs.get("disc", "")),
        "sidelobe_fraction": float(model.transits[0].attrs.get("sidelobe_fraction", 0.0)),
        "ephemeris": sc.mission.ephemeris,
        "params": params,
        **({"shape_params": shape_params} if shape_params else {}),
        "transits": transits,
        **diag,
        "converged": converged(diag, R_HAT_MAX, ESS_MIN),
        "max_abs_z": max((abs(p["z"]) for p in every if not math.isnan(p["z"])), default=0.0),
        "chi2_dof_map": float(fit["chi2_dof"]),
        "draws": {
            "sigma_arcmin": keep["sigma_arcmin"].tolist(),
            "r_k_mk": keep["r_k_mk"].tolist(),
            "sphere_factor": np.asarray(factor).tolist(),
            **extra,
        },
    }
