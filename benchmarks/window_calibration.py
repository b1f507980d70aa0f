"""Calibration of the window B_l^2 of beam posteriors over simulations: window SBC (issue 17).

``python benchmarks/window_calibration.py --name NAME [--scenario TOML]
[--models elliptical hermite4 ...] [--first-seed 0 --n-seeds 40] [--nuts]
[--chains 2 --warmup 300 --draws 500] [--lmax 800] [--l-check 600]
[--tau3 T --tau-ratio R] [--work DIR] [--summarize]``

For each simulation seed S..S+N-1 of the scenario (its beam fixed, the noise and pointing
errors drawn from the seed): fit each model (MAP-Laplace,
``workflow.select.laplace_posterior``, 2 x 500 draws, by default; ``--nuts``: NUTS
2 x (300 + 500)), compute each posterior's B_l^2 draws (``products.window.compute.
draw_windows``: the closed form, or the Hankel transform of the Gauss-Hermite beam about its
centroid) and the input beam's (``beam_window``: closed form or the grid's ducc0 transform
about its centroid), and record per model: z = (truth - median) / sd of B_l^2 over the draws
at l = 50, 100, ..., 600; whether the 68/95 % central bands hold the truth there; how many
l in 1..l_check lie outside each band; and the PSIS-LOO table of the models
(``products.compare.compare_posteriors``: its table, its choice, the agreement record of
``agreement.py``), and the band of B_l^2 of each selection rule:

- ``agreement``: the rule of ``select_model`` until commit acc172c (2026-12-16): the fewest
  parameters within 2 dse whose median window and r_k Omega lie inside the richest's 95 %
  intervals (the first of the agreement record's ``interchangeable``);
- ``parsimony``: the fewest parameters within 2 dse of the best;
- ``richest``: the richest model within 2 dse (the agreement test's reference; what
  ``select_model`` keeps since acc172c);
- ``envelope``: the union of the LOO-equivalent models' bands (lowest lo, highest hi; the
  window ``run --model auto`` reports since then);
- ``stacking``: the LOO-stacking mixture of the LOO-equivalent models (weights re-fitted on
  that subset, :func:`stacking_weights`), sampled as ``beaminfer window --stack`` does;
- ``agreement_stack``: what ``run --model auto`` reported before acc172c (the stacked mixture
  of the models the agreement test found interchangeable);
- ``agreement_envelope``: the union of the bands of those models;
- ``richest_simultaneous``, ``agreement_simultaneous``: the richest's or the agreement rule's
  model's
  simultaneous 95 % band (:func:`simultaneous_band`: 95 % of its draws lie inside at every
  l), the band for the question "inside at every l <= l_check";
- ``envelope_simultaneous``, ``stacking_simultaneous``: the union of the LOO-equivalent
  models' simultaneous bands; the simultaneous band of their stacked mixture.

The rules are evaluated offline, from each seed's files, whenever the seeds are pooled
(a new rule needs no new fits).

Every seed's result is its own file (``WORK/NAME/seed_<S>.json`` and ``.npz`` with the B_l^2
draws up to l_check and the per-ring elpd_loo); a seed whose file exists is skipped, so an
ensemble runs in pieces. Each run (and ``--summarize`` alone) then pools every seed file
of NAME into ``docs/figures/window_calibration_<NAME>.json``: coverage rates with binomial
errors, the z distribution (mean, sd and their standard errors) per model and l, and per
rule the rate of "every l <= l_check inside the 95 % band" and its mean width. The
models' set is the same for every seed of a NAME (a new set needs a new NAME).

``--tau3`` / ``--tau-ratio`` set ``beams.shapelets.TAU_3`` / ``TAU_RATIO`` (the prior sd of
the Gauss-Hermite coefficients) for this process only: a prior experiment.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

# median +- c sd with 95 % of the draws inside at every l at once (moved to the library)
from beaminfer.products.window.compute import simultaneous_band

ROOT = Path(__file__).resolve().parents[1]
CHECK_L = (50, 100, 200, 300, 400, 500, 600)
#: Central band quantiles: 95 % lo, 68 % lo, median, 68 % hi, 95 % hi.
LEVELS = (0.025, 0.15865525393145707, 0.5, 0.8413447460685429, 0.975)
RULES = (
    "agreement",
    "parsimony",
    "richest",
    "envelope",
    "stacking",
    "agreement_stack",
    "agreement_envelope",
    "richest_simultaneous",
    "agreement_simultaneous",
    "envelope_simultaneous",
    "stacking_simultaneous",
)


def stacking_weights(loo_i: np.ndarray) -> np.ndarray:
    """LOO stacking weights: maximise sum_i log sum_k w_k exp(elpd_loo_ik) on the simplex.

    Parameters
    ----------
    loo_i : numpy.ndarray, shape (K, n)
        Each model's pointwise leave-one-out log predictive density.

    Returns
    -------
    numpy.ndarray, shape (K,)
        The weights (>= 0, sum 1); ``[1.0]`` for one model.
    """
    from scipy.optimize import minimize
    from scipy.special import logsumexp, softmax

    loo_i = np.asarray(loo_i, dtype=np.float64)
    k = loo_i.shape[0]
    if k == 1:
        return np.ones(1)

    def objective(free):
        z = np.concatenate([free, [0.0]])
        logw = z - logsumexp(z)
        lp = logsumexp(loo_i + logw[:, None], axis=0)
        # gradient of -sum_i lp_i wrt z: -(sum_i p_ki - n w_k), p_ki the responsibilities
        p = np.exp(loo_i + logw[:, None] - lp[None, :])
        grad = -(p.sum(axis=1) - loo_i.shape[1] * np.exp(logw))
        return -lp.sum(), grad[:-1]

    res = minimize(objective, np.zeros(k - 1), jac=True, method="BFGS")
    return softmax(np.concatenate([res.x, [0.0]]))


def band_check(lo: np.ndarray, hi: np.ndarray, truth: np.ndarray) -> dict:
    """Where the truth lies outside a band, and the band's relative width, for l >= 1.

    Parameters
    ----------
    lo, hi : numpy.ndarray, shape (l_check + 1,)
        The band's edges of B_l^2.
    truth : numpy.ndarray, shape (l_check + 1,)
        The input beam's B_l^2.

    Returns
    -------
    dict
        ``outside`` (count of l in 1..l_check outside), ``outside_ranges``, ``covers_all``,
        ``half_width_rel`` ((hi - lo) / (2 truth) at :data:`CHECK_L`) and
        ``mean_half_width_rel`` (its mean over l = 1..l_check).
    """
    from beaminfer.products.compare.agreement import multipole_runs

    ell = np.arange(1, truth.size)
    out = ell[(truth[1:] < lo[1:]) | (truth[1:] > hi[1:])]
    half = (hi - lo) / (2.0 * truth)
    return {
        "outside": int(out.size),
        "outside_ranges": multipole_runs(out),
        "covers_all": bool(out.size == 0),
        "half_width_rel": {str(x): float(half[x]) for x in CHECK_L if x < truth.size},
        "mean_half_width_rel": float(np.mean(half[1:])),
    }


def model_record(bl2: np.ndarray, truth: np.ndarray) -> dict:
    """z, band coverage at :data:`CHECK_L` and the misses of one posterior's B_l^2 draws.

    Parameters
    ----------
    bl2 : numpy.ndarray, shape (n_draws, l_check + 1)
        B_l^2 per draw.
    truth : numpy.ndarray, shape (l_check + 1,)
        The input beam's B_l^2.

    Returns
    -------
    dict
        ``z`` ((truth - median) / sd), ``in68``, ``in95`` per l of :data:`CHECK_L`; ``band95``
        and ``band68`` (:func:`band_check`); ``truth_over_median_minus_1``.
    """
    q = np.quantile(bl2, LEVELS, axis=0)
    sd = np.std(bl2, axis=0, ddof=1)
    at = [x for x in CHECK_L if x < truth.size]
    return {
        "z": {str(x): float((truth[x] - q[2][x]) / sd[x]) for x in at},
        "in68": {str(x): bool(q[1][x] <= truth[x] <= q[3][x]) for x in at},
        "in95": {str(x): bool(q[0][x] <= truth[x] <= q[4][x]) for x in at},
        "truth_over_median_minus_1": {str(x): float(truth[x] / q[2][x] - 1) for x in at},
        "band95": band_check(q[0], q[4], truth),
        "band68": band_check(q[1], q[3], truth),
    }


def rule_bands(models, table: dict, interchangeable, bl2, loo_i, seed: int):
    """The 95 % band of B_l^2 (lo, hi) each selection rule of :data:`RULES` reports.

    Parameters
    ----------
    models : list of str
        The models fitted.
    table : dict
        name -> ``{"elpd_diff", "dse", "n_params", "elpd_loo"}`` (the LOO table's rows).
    interchangeable : list of str
        The models the agreement test found interchangeable with the richest, fewest
        parameters first (the agreement record's; the one model when only one is within
        2 dse).
    bl2 : dict
        name -> B_l^2 draws.
    loo_i : dict
        name -> pointwise elpd_loo.
    seed : int
        Seed of the mixtures' subsets.

    Returns
    -------
    dict
        rule -> ``{"models", "weights"?, "lo", "hi"}``.
    """
    from beaminfer.products.combine.stacking import stack_windows

    equiv, parsimony, richest = loo_sets(models, table)
    selected = interchangeable[0]

    def q(x):
        return np.quantile(x, (LEVELS[0], LEVELS[4]), axis=0)

    out = {}
    for rule, name in (("agreement", selected), ("parsimony", parsimony), ("richest", richest)):
        lo, hi = q(bl2[name])
        out[rule] = {"models": [name], "lo": lo, "hi": hi}
    edges = np.array([q(bl2[m]) for m in equiv])
    out["envelope"] = {"models": equiv, "lo": edges[:, 0].min(0), "hi": edges[:, 1].max(0)}
    edges = np.array([q(bl2[m]) for m in interchangeable])
    out["agreement_envelope"] = {
        "models": list(interchangeable),
        "lo": edges[:, 0].min(0),
        "hi": edges[:, 1].max(0),
    }
    for rule, name in (("richest_simultaneous", richest), ("agreement_simultaneous", selected)):
        lo, hi = simultaneous_band(bl2[name])
        out[rule] = {"models": [name], "lo": lo, "hi": hi}
    edges = np.array([simultaneous_band(bl2[m]) for m in equiv])
    out["envelope_simultaneous"] = {
        "models": equiv,
        "lo": edges[:, 0].min(0),
        "hi": edges[:, 1].max(0),
    }
    for rule, names in (("stacking", equiv), ("agreement_stack", list(interchangeable))):
        w = stacking_weights(np.array([loo_i[m] for m in names]))
        mix, _ = stack_windows([bl2[m] for m in names], w, seed=seed)
        lo, hi = q(mix)
        out[rule] = {"models": names, "weights": [float(x) for x in w], "lo": lo, "hi": hi}
        if rule == "stacking":
            lo, hi = simultaneous_band(mix)
            out["stacking_simultaneous"] = dict(out[rule], lo=lo, hi=hi)
    return out


def loo_sets(models, table: dict) -> tuple[list, str, str]:
    """The LOO-equivalent models (within 2 dse of the best), the fewest-parameter and the
    richest of them (ties: the higher elpd_loo).

    Parameters
    ----------
    models : list of str
        The models fitted.
    table : dict
        name -> ``{"elpd_diff", "dse", "n_params", "elpd_loo"}``.

    Returns
    -------
    tuple
        (list in ``models`` order, parsimony's choice, the richest).
    """
    equiv = [m for m in models if table[m]["elpd_diff"] <= 2.0 * table[m]["dse"]]
    by_size = sorted(equiv, key=lambda m: (table[m]["n_params"], -table[m]["elpd_loo"]))
    richest = sorted(equiv, key=lambda m: (-table[m]["n_params"], -table[m]["elpd_loo"]))[0]
    return equiv, by_size[0], richest


def offline_rules(rec: dict, arrays) -> dict:
    """:func:`rule_bands` and :func:`band_check` of every rule from one seed's files.

    Parameters
    ----------
    rec : dict
        The seed's JSON record (its ``compare`` block).
    arrays : mapping
        The seed's ``.npz`` (``bl2_<model>``, ``loo_<model>``, ``truth_bl2``).

    Returns
    -------
    dict
        rule -> ``models``, ``weights`` (mixtures) and :func:`band_check`'s keys.
    """
    models = list(rec["models"])
    comp = rec["compare"]
    bl2 = {m: np.asarray(arrays[f"bl2_{m}"], dtype=np.float64) for m in models}
    loo_i = {m: np.asarray(arrays[f"loo_{m}"]) for m in models}
    truth = np.asarray(arrays["truth_bl2"])
    inter = comp["agreement"].get("interchangeable") or [comp["selected"]]
    bands = rule_bands(models, comp["table"], inter, bl2, loo_i, rec["seed"])
    return {
        r: {k: v for k, v in b.items() if k not in ("lo", "hi")}
        | band_check(b["lo"], b["hi"], truth)
        for r, b in bands.items()
    }


def _posterior(ds, model: str, args, seed: int):
    import beaminfer
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.workflow.select import laplace_posterior

    if args.nuts:
        return beaminfer.sample(
            [ds], model, chains=args.chains, draws=args.draws, warmup=args.warmup, seed=seed
        )
    bm = build_model([ds], model)
    fit = fit_map(bm, strict=False)
    return laplace_posterior(bm, fit, chains=args.chains, draws=args.draws, seed=seed)


def _pointwise_loo(idatas: dict) -> dict:
    """Per-ring elpd_loo of each posterior over the rings some model's likelihood varies on."""
    import arviz as az

    from beaminfer.products.compare.compute import CONSTANT_RING_NATS
    from beaminfer.products.compare.read import POINTWISE_VAR, loo_data, pointwise

    pts = {m: pointwise(idata) for m, idata in idatas.items()}
    spans = [np.ptp(p.reshape(-1, p.shape[-1]), axis=0) for p in pts.values()]
    keep = np.max(spans, axis=0) >= CONSTANT_RING_NATS
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {
            m: np.asarray(
                az.loo(loo_data(p[..., keep]), pointwise=True, var_name=POINTWISE_VAR).loo_i
            )
            for m, p in pts.items()
        }


def _variant_windows(draws, lmax: int) -> dict:
    """B_l^2 of a Gauss-Hermite posterior's draws with parts of the series switched off."""
    from dataclasses import replace

    from beaminfer.products.window.compute import draw_windows

    def with_coeffs(keep):
        return {k: v if keep(k) else np.zeros_like(v) for k, v in draws.coeffs.items()}

    def parity(k):
        return (int(k[1]) + int(k[2])) % 2

    out = {"full": draw_windows(draws, lmax) ** 2}
    out["odd_off"] = (
        draw_windows(replace(draws, coeffs=with_coeffs(lambda k: parity(k) == 0)), lmax) ** 2
    )
    out["even_off"] = (
        draw_windows(replace(draws, coeffs=with_coeffs(lambda k: parity(k) == 1)), lmax) ** 2
    )
    out["gaussian_part"] = (
        draw_windows(replace(draws, coeffs=with_coeffs(lambda k: False)), lmax) ** 2
    )
    out["about_gaussian_centre"] = draw_windows(draws, lmax, centre="gaussian") ** 2
    return out


def diagnose_seed(scenario: Path, seed: int, truth: np.ndarray, args) -> dict:
    """Parameter z's and the z of B_l^2 with parts of the series off, per model, one seed.

    z = (truth - median) / sd over the draws: for sigma, g1 = ln r cos 2 eps, g2 = ln r
    sin 2 eps (truth: the scenario's Gaussian), each a_ij (truth 0) and B_l^2 at
    :data:`CHECK_L` for the full beam and the variants of :func:`_variant_windows`.
    """
    import beaminfer
    from beaminfer.config.scenario import load
    from beaminfer.products.window.compute import draw_windows, shape_coordinates
    from beaminfer.products.window.read import posterior_draws

    b = load(scenario).beam
    tg1, tg2 = shape_coordinates(b.r, b.eps_deg)
    (ds,) = beaminfer.simulate_scenario(scenario, seed=seed)
    rec = {"seed": seed, "models": {}}

    def z(x, t):
        return float((t - np.median(x)) / np.std(x, ddof=1))

    for model in args.models:
        d = posterior_draws(_posterior(ds, model, args, seed), model)
        g1, g2 = shape_coordinates(d.r, d.eps_deg)
        par = {
            "sigma": z(d.sigma_arcmin, b.sigma_arcmin),
            "g1": z(g1, float(tg1)),
            "g2": z(g2, float(tg2)),
        }
        par |= {k: z(v, 0.0) for k, v in d.coeffs.items()}
        sd = {
            "sigma": float(np.std(d.sigma_arcmin)),
            **{k: float(np.std(v)) for k, v in d.coeffs.items()},
        }
        med = {k: float(np.median(v)) for k, v in d.coeffs.items()}
        vs = (
            _variant_windows(d, args.lmax) if d.order else {"full": draw_windows(d, args.lmax) ** 2}
        )
        rec["models"][model] = {
            "param_z": par,
            "param_sd": sd,
            "coeff_median": med,
            "bl2_z": {
                name: {str(x): z(v[:, x], truth[x]) for x in CHECK_L} for name, v in vs.items()
            },
        }
        print(
            seed,
            model,
            {k: round(v, 2) for k, v in par.items()},
            {n: round(v["100"], 2) for n, v in rec["models"][model]["bl2_z"].items()},
            flush=True,
        )
    return rec


def run_seed(scenario: Path, seed: int, truth: np.ndarray, args) -> tuple[dict, dict]:
    """Simulate one seed, fit every model, and record it (the JSON record, the arrays)."""
    import beaminfer
    from beaminfer.products.compare import compare_posteriors
    from beaminfer.products.window.compute import draw_windows
    from beaminfer.products.window.read import posterior_draws

    t0 = time.perf_counter()
    (ds,) = beaminfer.simulate_scenario(scenario, seed=seed)
    idatas, bl2, rec, timing = {}, {}, {"seed": seed, "models": {}}, {}
    upto = args.l_check + 1
    for model in args.models:
        t = time.perf_counter()
        idatas[model] = _posterior(ds, model, args, seed)
        timing[f"fit_{model}_s"] = round(time.perf_counter() - t, 1)
        t = time.perf_counter()
        bl = draw_windows(posterior_draws(idatas[model], model), args.lmax)
        bl2[model] = (bl**2)[:, :upto]
        timing[f"window_{model}_s"] = round(time.perf_counter() - t, 1)
        rec["models"][model] = model_record(bl2[model], truth)
    t = time.perf_counter()
    comp = compare_posteriors(list(idatas.items()))
    loo_i = _pointwise_loo(idatas)
    cols = ("elpd_loo", "se", "elpd_diff", "dse", "weight", "p_loo", "max_pareto_k", "n_params")
    table = {str(n): {c: float(comp.table.loc[n, c]) for c in cols} for n in comp.table.index}
    interchangeable = comp.agreement.get("interchangeable") or [comp.selected]
    rules = rule_bands(args.models, table, interchangeable, bl2, loo_i, seed)
    rec["compare"] = {
        "table": table,
        "selected": comp.selected,
        "parsimony": loo_sets(args.models, table)[1],
        "agreement_choice": interchangeable[0],
        "agreement": comp.agreement,
        "loo_equivalent": rules["envelope"]["models"],
    }
    rec["rules"] = {
        r: {k: v for k, v in b.items() if k not in ("lo", "hi")}
        | band_check(b["lo"], b["hi"], truth)
        for r, b in rules.items()
    }
    timing["compare_s"] = round(time.perf_counter() - t, 1)
    rec["timing"] = timing
    rec["wall_s"] = round(time.perf_counter() - t0, 1)
    arrays = {f"bl2_{m}": v.astype(np.float32) for m, v in bl2.items()}
    arrays |= {f"loo_{m}": v for m, v in loo_i.items()}
    arrays["truth_bl2"] = truth
    return rec, arrays


def _rate(flags) -> dict:
    flags = np.asarray(list(flags), dtype=float)
    n = flags.size
    p = float(flags.mean()) if n else math.nan
    return {"rate": p, "binomial_sd": math.sqrt(p * (1 - p) / n) if n else math.nan, "n": n}


def _zstats(z) -> dict:
    z = np.asarray(list(z), dtype=float)
    n = z.size
    sd = float(np.std(z, ddof=1)) if n > 1 else math.nan
    return {
        "mean": float(z.mean()),
        "mean_se": sd / math.sqrt(n),
        "sd": sd,
        "sd_se": sd / math.sqrt(2 * (n - 1)) if n > 1 else math.nan,
        "n": n,
    }


def summarize(records: list[dict], models, l_check: int) -> dict:
    """Pool the seeds: per model and l coverage and z; per rule coverage of every l and width.

    Parameters
    ----------
    records : list of dict
        Per-seed records of :func:`run_seed`.
    models : list of str
        The models.
    l_check : int
        The largest l checked.

    Returns
    -------
    dict
        ``models`` -> l -> ``coverage68``, ``coverage95`` (rate, binomial sd), ``z``
        (mean, sd with standard errors), plus ``covers_all95`` and ``mean_outside95``;
        ``rules`` -> ``covers_all95``, ``mean_outside95``, ``mean_half_width_rel`` and its
        values at l = 100, 300, 600; ``kept`` (how often each model is each rule's choice).
    """
    at = [str(x) for x in CHECK_L if x <= l_check]
    out = {"models": {}, "rules": {}, "kept": {}}
    for m in models:
        rs = [r["models"][m] for r in records]
        out["models"][m] = {
            "by_l": {
                x: {
                    "coverage68": _rate(r["in68"][x] for r in rs),
                    "coverage95": _rate(r["in95"][x] for r in rs),
                    "z": _zstats(r["z"][x] for r in rs),
                }
                for x in at
            },
            "covers_all95": _rate(r["band95"]["covers_all"] for r in rs),
            "covers_all68": _rate(r["band68"]["covers_all"] for r in rs),
            "covers_all_simultaneous95": _rate(r["simultaneous95"]["covers_all"] for r in rs),
            "mean_half_width_simultaneous95_rel": float(
                np.mean([r["simultaneous95"]["mean_half_width_rel"] for r in rs])
            ),
            "mean_outside95": float(np.mean([r["band95"]["outside"] for r in rs])),
            "mean_half_width95_rel": float(
                np.mean([r["band95"]["mean_half_width_rel"] for r in rs])
            ),
        }
    for rule in RULES:
        rs = [r["rules"][rule] for r in records]
        out["rules"][rule] = {
            "covers_all95": _rate(r["covers_all"] for r in rs),
            "mean_outside95": float(np.mean([r["outside"] for r in rs])),
            "mean_half_width_rel": float(np.mean([r["mean_half_width_rel"] for r in rs])),
            "half_width_rel": {
                x: float(np.mean([r["half_width_rel"][x] for r in rs]))
                for x in ("100", "300", "600")
                if x in rs[0]["half_width_rel"]
            },
        }
        kept = [",".join(r["models"]) for r in rs]
        out["kept"][rule] = {k: kept.count(k) for k in sorted(set(kept))}
    return out


def _pm(d: dict, key: str = "rate", err: str = "binomial_sd") -> str:
    return f"{d[key]:.2f}+-{d[err]:.2f}"


def _print_summary(s: dict) -> None:
    for m, v in s["models"].items():
        print(
            f"{m}: all l in 95 %: {_pm(v['covers_all95'])}, mean outside "
            f"{v['mean_outside95']:.0f}; all l in the simultaneous 95 % band: "
            f"{_pm(v['covers_all_simultaneous95'])}"
        )
        for x, b in v["by_l"].items():
            z = b["z"]
            print(
                f"  l={x:>3}: cov68 {_pm(b['coverage68'])}  cov95 {_pm(b['coverage95'])}"
                f"  z {_pm(z, 'mean', 'mean_se')} sd {_pm(z, 'sd', 'sd_se')}"
            )
    for rule, v in s["rules"].items():
        print(
            f"{rule:>10}: covers all {_pm(v['covers_all95'])}"
            f"  mean outside {v['mean_outside95']:6.1f}"
            f"  mean half-width {v['mean_half_width_rel']:.4f}  kept {s['kept'][rule]}"
        )


def _diagnose(scenario: Path, work: Path, settings: dict, args) -> int:
    from beaminfer.beams.scenario import scenario_beam
    from beaminfer.config.scenario import load
    from beaminfer.formats.provenance import version_record
    from beaminfer.products.window.compute import beam_window

    truth = beam_window(scenario_beam(load(scenario)), args.lmax) ** 2
    records = []
    for seed in range(args.first_seed, args.first_seed + args.n_seeds):
        path = work / f"diagnose_{seed:05d}.json"
        if path.exists() and json.loads(path.read_text())["settings"] == settings:
            records.append(json.loads(path.read_text()))
            continue
        rec = diagnose_seed(scenario, seed, truth, args) | {"settings": settings}
        path.write_text(json.dumps(rec, indent=1) + "\n")
        records.append(rec)
    summary = {}
    for m in args.models:
        rs = [r["models"][m] for r in records]
        summary[m] = {
            "param_z": {k: _zstats(r["param_z"][k] for r in rs) for k in rs[0]["param_z"]},
            "param_sd_mean": {
                k: float(np.mean([r["param_sd"][k] for r in rs])) for k in rs[0]["param_sd"]
            },
            "bl2_z": {
                n: {x: _zstats(r["bl2_z"][n][x] for r in rs) for x in ("100", "300", "600")}
                for n in rs[0]["bl2_z"]
            },
        }
        for k, v in summary[m]["param_z"].items():
            print(f"{m} {k:>6}: z mean {_pm(v, 'mean', 'mean_se')} sd {_pm(v, 'sd', 'sd_se')}")
        for n, v in summary[m]["bl2_z"].items():
            print(
                f"{m} B_l^2 {n:>22}: "
                + "  ".join(f"l={x} z {w['mean']:+.2f} sd {w['sd']:.2f}" for x, w in v.items())
            )
    doc = {
        "version": version_record(),
        "date": time.strftime("%Y-%m-%d"),
        "command": "python benchmarks/window_calibration.py " + " ".join(sys.argv[1:]),
        **settings,
        "seeds": [r["seed"] for r in records],
        "summary": summary,
        "per_seed": [{k: v for k, v in r.items() if k != "settings"} for r in records],
    }
    out = (
        Path(args.out)
        if args.out
        else ROOT / "docs" / "figures" / f"window_calibration_{args.name}.json"
    )
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


def main(argv=None) -> int:
    """Run (or resume) the seeds, then pool every seed file of the name."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", required=True, help="the ensemble's name (its files)")
    ap.add_argument("--scenario", default=str(ROOT / "models" / "paper_jupiter1_elliptical.toml"))
    ap.add_argument("--models", nargs="+", default=["elliptical", "hermite4"])
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--n-seeds", type=int, default=40)
    ap.add_argument("--nuts", action="store_true", help="NUTS instead of MAP-Laplace draws")
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--draws", type=int, default=500)
    ap.add_argument("--lmax", type=int, default=800)
    ap.add_argument("--l-check", type=int, default=600)
    ap.add_argument("--tau3", type=float, default=None, help="override shapelets.TAU_3")
    ap.add_argument("--tau-ratio", type=float, default=None, help="override shapelets.TAU_RATIO")
    ap.add_argument("--work", default=str(ROOT / "build" / "window_calibration"))
    ap.add_argument("--out", default=None, help="default docs/figures/window_calibration_NAME.json")
    ap.add_argument("--summarize", action="store_true", help="only pool the existing seed files")
    ap.add_argument(
        "--diagnose",
        action="store_true",
        help="instead: per model the z of each parameter and of B_l^2 with the series' odd or "
        "even modes off, about the Gaussian centre, or the Gaussian part alone",
    )
    args = ap.parse_args(argv)

    from beaminfer.beams import shapelets
    from beaminfer.beams.scenario import scenario_beam
    from beaminfer.config.scenario import load
    from beaminfer.formats.provenance import version_record
    from beaminfer.products.window.compute import beam_window
    from beaminfer.runtime import configure

    if args.tau3 is not None:
        shapelets.TAU_3 = args.tau3
    if args.tau_ratio is not None:
        shapelets.TAU_RATIO = args.tau_ratio
    configure()
    scenario = Path(args.scenario).resolve()
    work = Path(args.work) / args.name
    work.mkdir(parents=True, exist_ok=True)
    settings = {
        "scenario": str(scenario.relative_to(ROOT) if scenario.is_relative_to(ROOT) else scenario),
        "models": list(args.models),
        "posterior": f"NUTS {args.chains} x ({args.warmup} + {args.draws})"
        if args.nuts
        else f"MAP-Laplace {args.chains} x {args.draws}",
        "lmax": args.lmax,
        "l_check": args.l_check,
        "tau3": shapelets.TAU_3,
        "tau_ratio": shapelets.TAU_RATIO,
    }
    if args.diagnose:
        return _diagnose(scenario, work, settings, args)
    if not args.summarize:
        truth = beam_window(scenario_beam(load(scenario)), args.lmax)[: args.l_check + 1] ** 2
        for seed in range(args.first_seed, args.first_seed + args.n_seeds):
            path = work / f"seed_{seed:05d}.json"
            if path.exists():
                old = json.loads(path.read_text())["settings"]
                if old != settings:
                    raise SystemExit(f"{path} was made with other settings: {old}")
                print(f"seed {seed}: done before", flush=True)
                continue
            rec, arrays = run_seed(scenario, seed, truth, args)
            rec["settings"] = settings
            rec["command"] = "python benchmarks/window_calibration.py " + " ".join(sys.argv[1:])
            np.savez_compressed(work / f"seed_{seed:05d}.npz", **arrays)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(rec, indent=1) + "\n")
            tmp.replace(path)
            line = {m: r["band95"]["outside"] for m, r in rec["models"].items()}
            rules = {r: v["outside"] for r, v in rec["rules"].items()}
            z100 = {m: round(r["z"]["100"], 2) for m, r in rec["models"].items()}
            print(
                f"seed {seed} ({rec['wall_s']} s): outside95 {line}; z(100) {z100}; "
                f"kept {rec['compare']['selected']}, parsimony {rec['compare']['parsimony']}; "
                f"rules outside {rules}",
                flush=True,
            )
    records = []
    for path in sorted(work.glob("seed_*.json")):
        rec = json.loads(path.read_text())
        if rec["settings"] == settings:
            with np.load(path.with_suffix(".npz")) as arrays:
                rec["rules"] = offline_rules(rec, arrays)
                for m, mrec in rec["models"].items():
                    lo, hi = simultaneous_band(np.asarray(arrays[f"bl2_{m}"], dtype=np.float64))
                    mrec["simultaneous95"] = band_check(lo, hi, np.asarray(arrays["truth_bl2"]))
            records.append(rec)
    if not records:
        raise SystemExit(f"no seed files for these settings in {work}")
    seeds = [r["seed"] for r in records]
    summary = summarize(records, args.models, args.l_check)
    _print_summary(summary)
    doc = {
        "version": version_record(),
        "date": time.strftime("%Y-%m-%d"),
        "command": "python benchmarks/window_calibration.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        **settings,
        "run_commands": sorted({r["command"] for r in records if "command" in r}),
        "seeds": seeds,
        "n_seeds": len(seeds),
        "summary": summary,
        "per_seed": [
            {
                "seed": r["seed"],
                "wall_s": r["wall_s"],
                "models": {
                    m: {
                        "z": v["z"],
                        "in68": v["in68"],
                        "in95": v["in95"],
                        "outside95": v["band95"]["outside"],
                        "outside95_ranges": v["band95"]["outside_ranges"],
                        "outside68": v["band68"]["outside"],
                        "outside_simultaneous95": v["simultaneous95"]["outside"],
                    }
                    for m, v in r["models"].items()
                },
                "loo": {
                    m: {k: t[k] for k in ("elpd_diff", "dse", "weight", "n_params")}
                    for m, t in r["compare"]["table"].items()
                },
                "selected_at_fit": r["compare"]["selected"],
                "agreement_choice": r["rules"]["agreement"]["models"][0],
                "parsimony": r["rules"]["parsimony"]["models"][0],
                "richest": r["rules"]["richest"]["models"][0],
                "loo_equivalent": r["compare"]["loo_equivalent"],
                "rules": {
                    k: {
                        "models": v["models"],
                        "weights": v.get("weights"),
                        "outside95": v["outside"],
                        "mean_half_width_rel": v["mean_half_width_rel"],
                    }
                    for k, v in r["rules"].items()
                },
            }
            for r in records
        ],
    }
    out = (
        Path(args.out)
        if args.out
        else ROOT / "docs" / "figures" / f"window_calibration_{args.name}.json"
    )
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(out)
    print(f"wrote {out} ({len(seeds)} seeds)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
