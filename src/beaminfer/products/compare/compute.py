"""PSIS-LOO comparison of beam posteriors and the selection rule for ``--model auto``."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.products.compare.agreement import agreement, derived_products, describe
from beaminfer.products.compare.read import POINTWISE_VAR, complexity, loo_data, pointwise

#: A model within this many standard errors of the difference (dse) of the best
#: model's elpd_loo counts as equally good (:func:`select_model`).
DSE_FACTOR = 2.0
#: Pareto k above which PSIS-LOO's estimate for a ring is unreliable (ArviZ's 0.7).
PARETO_K_MAX = 0.7
#: A ring whose log-likelihood spans less than this (nats) over the draws of every
#: model is one the beam does not reach: its leave-one-out density is its likelihood,
#: the same for every model, and PSIS has no tail to fit (ArviZ gives k = inf); such
#: rings are left out of the comparison (counted in ``n_rings_constant``).
CONSTANT_RING_NATS = 1e-6
#: The table's columns, in order: ArviZ's and the Pareto-k diagnostics.
COLUMNS = (
    "rank",
    "elpd_loo",
    "se",
    "elpd_diff",
    "dse",
    "weight",
    "p_loo",
    "warning",
    "max_pareto_k",
    "n_pareto_k_bad",
    "n_rings",
    "n_rings_constant",
    "n_params",
)


@dataclass
class Comparison:
    """The result of :func:`compare_posteriors`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per model (index: name), best first, columns :data:`COLUMNS`:
        ArviZ's :func:`arviz.compare` table (elpd_loo, se, elpd_diff = d_loo, dse,
        weight, p_loo, warning) with each model's largest Pareto k, its count of rings
        above :data:`PARETO_K_MAX`, the rings compared and those left out
        (:data:`CONSTANT_RING_NATS`), and its natural beam parameters.
    pareto_k : dict
        name -> Pareto k of each compared ring (list).
    selected : str
        The model :func:`select_model`'s rule keeps.
    rule : str
        That rule, in words.
    agreement : dict
        The models within 2 dse of the best and what was checked among them
        (:func:`choose`): ``reference`` (the kept one), ``loo_equivalent``,
        ``interchangeable`` and, per simpler model checked,
        :func:`~beaminfer.products.compare.agreement.agreement`'s record.
    """

    table: object
    pareto_k: dict = field(default_factory=dict)
    selected: str = ""
    rule: str = ""
    agreement: dict = field(default_factory=dict)


RULE = (
    f"among the models whose elpd_loo is within {DSE_FACTOR:g} dse of the best's "
    f"(elpd_diff <= {DSE_FACTOR:g} dse), the one with the most natural beam parameters "
    "(the richest: its posterior carries the most beam freedom the data leave open); ties "
    "by the higher elpd_loo; whether each simpler one's derived products (medians of the "
    "window B_l^2 up to B_l^2 = 1e-3 and of r_k Omega_sphere per transit) lie inside its "
    "95 % intervals is recorded"
)


def compare_posteriors(named, products: dict | None = None) -> Comparison:
    """PSIS-LOO (leave one ring out) of each posterior and ArviZ's comparison table.

    Parameters
    ----------
    named : sequence of (str, arviz.InferenceData)
        Distinct model names and their posteriors (``beaminfer sample``), all of the
        same TODs.
    products : dict, optional
        A cache name -> :class:`~beaminfer.products.compare.agreement.Products` (or the
        reason it is unavailable) that the selection fills and reuses (pass the same
        dict to repeated comparisons of a growing set of posteriors).

    Returns
    -------
    Comparison
        The table, the Pareto k's and the selected model.

    Raises
    ------
    BeamInferError
        Fewer than two posteriors, or posteriors with different numbers of rings (not
        the same data).
    """
    import arviz as az

    named = list(named)
    if len(named) < 2:
        raise BeamInferError("compare needs at least two posteriors")
    points = {name: pointwise(idata) for name, idata in named}
    sizes = {name: int(p.shape[-1]) for name, p in points.items()}
    if len(set(sizes.values())) > 1:
        raise BeamInferError(f"posteriors of different data (rings per model: {sizes})")
    spans = [np.ptp(p.reshape(-1, p.shape[-1]), axis=0) for p in points.values()]
    informative = np.max(spans, axis=0) >= CONSTANT_RING_NATS
    if not informative.any():
        raise BeamInferError("no ring's log-likelihood varies over the draws: nothing to compare")
    loos, pareto_k = {}, {}
    with warnings.catch_warnings():
        # the Pareto-k warning is reported in the table, not as a Python warning
        warnings.simplefilter("ignore")
        for name, p in points.items():
            loos[name] = az.loo(
                loo_data(p[..., informative]), pointwise=True, var_name=POINTWISE_VAR
            )
            pareto_k[name] = np.asarray(loos[name].pareto_k).tolist()
        table = az.compare(loos, ic="loo", method="stacking", scale="log")
    table["max_pareto_k"] = [max(pareto_k[n]) for n in table.index]
    table["n_pareto_k_bad"] = [
        int(np.sum(np.asarray(pareto_k[n]) > PARETO_K_MAX)) for n in table.index
    ]
    table["n_rings"] = int(informative.sum())
    table["n_rings_constant"] = int((~informative).sum())
    n_params = {name: complexity(idata) for name, idata in named}
    table["n_params"] = [n_params[n] for n in table.index]
    table = table[list(COLUMNS)]
    cache = {} if products is None else products
    by_name = dict(named)

    def products_of(name):
        if name not in cache:
            try:
                cache[name] = derived_products(by_name[name], name)
            except BeamInferError as exc:
                cache[name] = str(exc)
        return cache[name]

    selected, record = choose(table, products_of)
    return Comparison(table, pareto_k, selected, RULE, record)


def choose(table, products_of=None) -> tuple[str, dict]:
    """The rule of :func:`select_model`, with the record of how it chose.

    Parameters
    ----------
    table : pandas.DataFrame
        The comparison table (columns ``elpd_loo``, ``elpd_diff``, ``dse``, ``n_params``).
    products_of : callable, optional
        name -> :class:`~beaminfer.products.compare.agreement.Products`, or a str saying
        why a posterior has none. None: no products (nothing is checked).

    Returns
    -------
    tuple
        The kept name and ``{"reference", "loo_equivalent", "interchangeable", "models"}``
        (empty when one model is within 2 dse): the kept (richest) model within 2 dse,
        every model within 2 dse (fewest parameters first; the run's window is their
        envelope), those whose products agree with the kept one's (it included), and per
        simpler model its agreement record (or ``{"unavailable": why}``).
    """
    ok = table[table["elpd_diff"] <= DSE_FACTOR * table["dse"]]
    simplest = ok.sort_values(["n_params", "elpd_loo"], ascending=[True, False], kind="stable")
    names = [str(n) for n in simplest.index]
    richest = ok.sort_values(["n_params", "elpd_loo"], ascending=[False, False], kind="stable")
    reference = str(richest.index[0])
    if len(names) == 1:
        return reference, {}
    record = {
        "reference": reference,
        "loo_equivalent": names,
        "interchangeable": [reference],
        "models": {},
    }
    if products_of is None:
        return reference, record
    ref = products_of(reference)
    if isinstance(ref, str):  # nothing to check against
        record["models"][reference] = {"unavailable": ref}
        return reference, record
    for name in names:
        if name == reference:
            continue
        own = products_of(name)
        rec = {"unavailable": own} if isinstance(own, str) else agreement(own, ref)
        record["models"][name] = rec
        if rec.get("agrees", False):
            record["interchangeable"].insert(-1, name)
    return reference, record


def select_model(comparison) -> str:
    """The model to keep: the richest one as good as the best by PSIS-LOO.

    Rule: among the models whose elpd_loo is within :data:`DSE_FACTOR` (2) standard
    errors of the difference of the best's (``elpd_diff <= 2 dse``), the one with the
    most natural beam parameters; ties go to the higher elpd_loo. Within 2 dse LOO does
    not rank the models, and the transit cannot tell their wings apart, but their windows
    differ: the richest posterior marginalises over the most of that freedom. Over
    simulations (docs/window.md, "Calibration of the window over simulations") its 95 %
    band holds the physical-optics beam's B_l^2 at every l <= 600 in 76 % of them, the
    simplest's (parsimony) in 8 %, and the simplest agreeing one's (the rule until
    2026-12-16) in 28 %; on a Gaussian beam 84 %, 92 % and 90 % (pointwise bands; with
    simultaneous bands 93 % and 92 % for the richest and the old rule). Whether each
    simpler model's products (:mod:`beaminfer.products.compare.agreement`) agree with the
    kept one's is recorded.

    Parameters
    ----------
    comparison : Comparison, pandas.DataFrame or sequence of (str, InferenceData)
        A comparison (its choice), the named posteriors (compared here), or a bare table
        (columns ``elpd_loo``, ``elpd_diff``, ``dse``, ``n_params``): the same rule,
        nothing checked.

    Returns
    -------
    str
        The selected model's name.
    """
    if isinstance(comparison, Comparison):
        return comparison.selected
    if hasattr(comparison, "columns"):
        return choose(comparison)[0]
    return compare_posteriors(comparison).selected


def format_table(comparison: Comparison) -> str:
    """The comparison table as text, with the selected model and the rule.

    Parameters
    ----------
    comparison : Comparison
        The result of :func:`compare_posteriors`.

    Returns
    -------
    str
        ArviZ's columns (elpd_diff is d_loo), the Pareto-k diagnostics, then the
        selection; ends with a newline.
    """
    t = comparison.table
    head = f"{'model':<22}{'rank':>5}{'elpd_loo':>12}{'se':>9}{'d_loo':>10}{'dse':>9}"
    head += f"{'weight':>8}{'p_loo':>8}{'max k':>7}{'k>0.7':>6}  warning"
    lines = [head]
    for name, r in t.iterrows():
        lines.append(
            f"{name:<22}{int(r['rank']):>5}{r['elpd_loo']:>12.2f}{r['se']:>9.2f}"
            f"{r['elpd_diff']:>10.2f}{r['dse']:>9.2f}{r['weight']:>8.3f}{r['p_loo']:>8.2f}"
            f"{r['max_pareto_k']:>7.2f}{int(r['n_pareto_k_bad']):>6}  {bool(r['warning'])}"
        )
    lines.append(f"selected: {comparison.selected} ({comparison.rule})")

    ref = comparison.agreement.get("reference")
    for name, rec in comparison.agreement.get("models", {}).items():
        lines.append(f"  {name} vs {ref} (reference): {describe(rec)}")
    return "\n".join(lines) + "\n"
