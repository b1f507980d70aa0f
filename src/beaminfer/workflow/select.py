"""``--model auto``: fit the beam-model sequence, compare by PSIS-LOO, keep LOO's choice.

The sequence is the elliptical Gaussian, then ``hermite3``, ``hermite4``, ... up to
:data:`ORDER_CAP`. Each candidate is sampled (its full set of products), then all the
candidates so far are compared (:func:`beaminfer.products.compare.compare_posteriors`,
leave one ring out). A candidate *improves* when its elpd_loo beats the best earlier
candidate's by more than :data:`~beaminfer.products.compare.DSE_FACTOR` (2) standard
errors of their pointwise difference. Stopping rule: the sequence stops after
:data:`PATIENCE` (2) successive candidates that do not improve, or at the cap (one
order that gains little is not the end: on the physical-optics beam hermite5 gains
little over hermite4 and hermite6 much over both). The model kept is
:func:`~beaminfer.products.compare.select_model`'s choice from the final comparison: among
the models within 2 dse of the best, the richest (most beam parameters); compare.csv and
compare.json record the table, each ring's Pareto k, whether the simpler ones' derived
products (window B_l^2, r_k Omega_sphere) agree with the kept one's, and the choice. The
run's window is the envelope of all the models within 2 dse (``candidates`` of
:func:`selection_record`; docs/window.md).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.beams import registry
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_text_atomic
from beaminfer.formats.posterior import read_posterior
from beaminfer.products.compare import DSE_FACTOR, compare_posteriors, write_compare
from beaminfer.products.compare.read import POINTWISE_VAR, loo_data, pointwise

#: ``beaminfer run --model auto``.
AUTO = "auto"
#: Highest Gauss-Hermite order ``--model auto`` tries (the models go to
#: :data:`~beaminfer.beams.registry.MAX_ORDER`).
ORDER_CAP = registry.MAX_ORDER
#: Successive candidates without improvement after which the sequence stops.
PATIENCE = 2
#: The model families a sequence can run after the elliptical Gaussian: ``hermite<n>``, or
#: ``hermite<n>w`` (the series plus the free radial wing profile, :mod:`beaminfer.beams.wings`).
FAMILIES = ("hermite", "wings")
#: The family ``--model auto`` runs.
FAMILY = "hermite"


def candidates(cap: int = ORDER_CAP, family: str = FAMILY) -> list[str]:
    """The beam models ``--model auto`` tries, in order.

    Parameters
    ----------
    cap : int
        The highest Gauss-Hermite order (3 ... :data:`~beaminfer.beams.registry.MAX_ORDER`).
    family : {"hermite", "wings"}
        The models after the elliptical Gaussian (:data:`FAMILIES`).

    Returns
    -------
    list of str
        elliptical, then hermite3 ... hermite<cap> (hermite3w ... for
        ``"wings"``).
    """
    if not registry.MIN_ORDER <= cap <= registry.MAX_ORDER:
        raise BeamInferError(
            f"order cap must be in {registry.MIN_ORDER}..{registry.MAX_ORDER}, got {cap}"
        )
    if family not in FAMILIES:
        raise BeamInferError(f"model family must be one of {FAMILIES}, got {family!r}")
    wings = family == "wings"
    return [
        "elliptical",
        *(registry.hermite_kind(n, wings) for n in range(registry.MIN_ORDER, cap + 1)),
    ]


@dataclass
class Selection:
    """The outcome of :func:`select_sequence`.

    Attributes
    ----------
    selected : str
        The kept model's kind.
    comparison : Comparison
        The final PSIS-LOO table of every candidate fitted.
    fitted : list of str
        The candidates fitted, in order.
    stop : str
        Why the sequence stopped, in words.
    history : list of dict
        After each candidate from the second on: ``kind``, ``best`` (the table's best),
        ``improvement`` (its elpd_loo over the best earlier candidate's) and ``dse``.
    """

    selected: str
    comparison: object
    fitted: list = field(default_factory=list)
    stop: str = ""
    history: list = field(default_factory=list)


def select_sequence(
    posterior_of: Callable, cap: int = ORDER_CAP, names=None, family: str = FAMILY
) -> Selection:
    """Fit the candidates in order until LOO stops improving; keep the rule's choice.

    Parameters
    ----------
    posterior_of : callable
        ``kind -> arviz.InferenceData`` (a posterior with a per-ring log_likelihood);
        called once per candidate fitted.
    cap : int
        The highest Gauss-Hermite order tried.
    names : callable, optional
        ``kind -> name`` in the comparison table (default: the kind itself).
    family : {"hermite", "wings"}
        The candidates after the elliptical (:func:`candidates`).

    Returns
    -------
    Selection
        The choice, the final table and the stopping reason.
    """
    name = names or (lambda kind: kind)
    fitted, history, stop, comparison = [], [], "", None
    posteriors, idle, products = [], 0, {}
    for kind in candidates(cap, family):
        posteriors.append((name(kind), posterior_of(kind)))
        fitted.append(kind)
        if len(posteriors) < 2:
            continue
        comparison = compare_posteriors(posteriors, products)
        t = comparison.table
        earlier = t.loc[[n for n, _ in posteriors[:-1]]]
        best_earlier = earlier["elpd_loo"].idxmax()
        gain = float(t.loc[name(kind), "elpd_loo"] - t.loc[best_earlier, "elpd_loo"])
        # the dse of the best earlier model's difference from the new one
        dse = pair_dse(posteriors, name(kind), best_earlier)
        improves = gain > DSE_FACTOR * dse
        history.append(
            {
                "kind": kind,
                "best": str(t.index[0]),
                "versus": str(best_earlier),
                "improvement": gain,
                "dse": dse,
                "improves": bool(improves),
            }
        )
        idle = 0 if improves else idle + 1
        if idle >= PATIENCE:
            stop = (
                f"{PATIENCE} successive candidates without improving elpd_loo by more than "
                f"{DSE_FACTOR:g} dse (the last: {kind}, {gain:+.1f} vs {best_earlier}, "
                f"dse {dse:.1f})"
            )
            break
    else:
        stop = f"reached the order cap ({cap})"
    kind_of = {name(k): k for k in fitted}
    return Selection(kind_of[comparison.selected], comparison, fitted, stop, history)


def pair_dse(posteriors, a: str, b: str) -> float:
    """The standard error of the pointwise elpd_loo difference of two models (ArviZ's dse).

    Parameters
    ----------
    posteriors : sequence of (str, arviz.InferenceData)
        Named posteriors.
    a, b : str
        The two names.

    Returns
    -------
    float
        sqrt(n var(elpd_i(a) - elpd_i(b))) over the rings both compare (those whose
        log-likelihood varies over the draws).
    """
    import arviz as az

    by_name = dict(posteriors)
    pts = {n: pointwise(by_name[n]) for n in (a, b)}
    spans = [np.ptp(p.reshape(-1, p.shape[-1]), axis=0) for p in pts.values()]
    keep = np.max(spans, axis=0) >= 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loo = {
            n: az.loo(loo_data(p[..., keep]), pointwise=True, var_name=POINTWISE_VAR)
            for n, p in pts.items()
        }
    diff = np.asarray(loo[a].loo_i) - np.asarray(loo[b].loo_i)
    return float(np.sqrt(diff.size * np.var(diff)))


def laplace_posterior(model, fit: dict, *, chains: int = 2, draws: int = 500, seed: int = 0):
    """The Laplace approximation of a MAP fit as a posterior (InferenceData), for LOO.

    theta = MAP + L z, L L^T the fit's covariance, z ~ N(0, I): the draws a sampler
    would give if the posterior were its Gaussian approximation, written through the
    same :func:`~beaminfer.infer.sample.to_inference_data` (so with the per-ring
    log-likelihood). Fast where NUTS would be slow (tests, quick selection), not a
    substitute for it in a run.

    Parameters
    ----------
    model : BeamModel
        The model fitted.
    fit : dict
        Its :func:`~beaminfer.infer.fit.fit_map` result (``_vec``, ``_cov``).
    chains, draws, seed : int
        Shape of the draws and their seed.

    Returns
    -------
    arviz.InferenceData
        With ``approximation = "laplace"`` among its posterior attributes.
    """
    from beaminfer.infer.programs import STAT_NAMES
    from beaminfer.infer.sample import NutsDraws, to_inference_data

    vec = np.asarray(fit["_vec"], float)
    chol = np.linalg.cholesky(np.asarray(fit["_cov"], float) + 1e-300 * np.eye(vec.size))
    z = np.random.default_rng([seed, 7]).standard_normal((chains, draws, vec.size))
    stats = {k: np.zeros((chains, draws)) for k in STAT_NAMES}
    stats["diverging"] = np.zeros((chains, draws), bool)
    res = NutsDraws(z=z, stats=stats, whitening=(vec, chol))
    info = {"chains": chains, "draws": draws, "warmup": 0, "seed": seed, "timing": {}}
    info["map"] = {k: fit[k] for k in ("chi2_dof", "dof") if k in fit}
    return to_inference_data(model, res, info, extra_attrs={"approximation": "laplace"})


def selection_record(selection: Selection, stems: dict) -> dict:
    """What the run's compare.json adds about the sequence (kept in the manifest too).

    Parameters
    ----------
    selection : Selection
        The outcome.
    stems : dict
        kind -> product stem of its files.

    Returns
    -------
    dict
        ``selected`` (kind), ``selected_stem``, ``fitted``, ``stop``, ``history``,
        ``order`` (the Gauss-Hermite order, 0 for the elliptical Gaussian) and
        ``candidates`` (kind -> stem): the models the run's window is made of, every model
        within 2 dse of the best LOO (:func:`~beaminfer.products.compare.compute.choose`'s
        ``loo_equivalent``; the kept model alone when no other is).
    """
    kind_of = {stems[k]: k for k in selection.fitted}
    agreed = selection.comparison.agreement.get("loo_equivalent", [])
    window = [kind_of[n] for n in agreed if n in kind_of] or [selection.selected]
    return {
        "selected": selection.selected,
        "selected_stem": stems[selection.selected],
        "order": registry.order_of(selection.selected),
        "fitted": list(selection.fitted),
        "candidates": {k: stems[k] for k in window},
        "stop": selection.stop,
        "history": selection.history,
    }


def run_selection(sample: Callable, out_dir, stem: Callable, cap: int = ORDER_CAP) -> dict:
    """Sample every candidate into ``out_dir``, compare, write compare.csv/json.

    Parameters
    ----------
    sample : callable
        ``kind -> dict of Path`` (:func:`~beaminfer.workflow.sample.sample_products` of
        that model; its ``posterior`` entry is read back).
    out_dir : path-like
        The run directory.
    stem : callable
        ``kind -> product stem``.
    cap : int
        The highest Gauss-Hermite order tried.

    Returns
    -------
    dict
        :func:`selection_record` plus ``paths`` (every file written, the candidates'
        products then compare.csv and compare.json).
    """
    paths, written = {}, []

    def posterior_of(kind):
        out = sample(kind)
        written.extend(out.values())
        paths[kind] = Path(out["posterior"])
        return read_posterior(paths[kind])

    sel = select_sequence(posterior_of, cap, names=stem)
    files = write_compare(sel.comparison, {stem(k): paths[k] for k in sel.fitted}, out_dir)
    record = selection_record(sel, {k: stem(k) for k in sel.fitted})
    compare_json = Path(files[1])
    data = json.loads(compare_json.read_text())
    data["sequence"] = record

    write_text_atomic(compare_json, json.dumps(data, indent=2) + "\n", force=True)
    return {**record, "paths": [*written, *files]}
