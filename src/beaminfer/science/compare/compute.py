"""PSIS-LOO comparison of beam posteriors and the selection rule for ``--model auto``."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.science.compare.read import POINTWISE_VAR, complexity, loo_data, pointwise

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
    """

    table: object
    pareto_k: dict = field(default_factory=dict)
    selected: str = ""
    rule: str = ""


RULE = (
    f"the model with the fewest natural beam parameters among those whose elpd_loo is "
    f"within {DSE_FACTOR:g} dse of the best's (elpd_diff <= {DSE_FACTOR:g} dse); "
    f"ties by the higher elpd_loo"
)


def compare_posteriors(named) -> Comparison:
    """PSIS-LOO (leave one ring out) of each posterior and ArviZ's comparison table.

    Parameters
    ----------
    named : sequence of (str, arviz.InferenceData)
        Distinct model names and their posteriors (``beaminfer sample``), all of the
        same TODs.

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
    return Comparison(table, pareto_k, select_model(table), RULE)


def select_model(comparison) -> str:
    """The model to keep: the simplest one as good as the best by PSIS-LOO.

    Rule: among the models whose elpd_loo is within :data:`DSE_FACTOR` (2) standard
    errors of the difference of the best's (``elpd_diff <= 2 dse``), the one with the
    fewest natural beam parameters; ties go to the higher elpd_loo. A richer model is
    kept only when it beats every simpler one by more than 2 dse.

    Parameters
    ----------
    comparison : Comparison, pandas.DataFrame or sequence of (str, InferenceData)
        A comparison, its table (columns ``elpd_loo``, ``elpd_diff``, ``dse``,
        ``n_params``), or the named posteriors (compared here).

    Returns
    -------
    str
        The selected model's name.
    """
    if isinstance(comparison, Comparison):
        table = comparison.table
    elif hasattr(comparison, "columns"):
        table = comparison
    else:
        table = compare_posteriors(comparison).table
    ok = table[table["elpd_diff"] <= DSE_FACTOR * table["dse"]]
    ok = ok.sort_values(["n_params", "elpd_loo"], ascending=[True, False], kind="stable")
    return str(ok.index[0])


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
    return "\n".join(lines) + "\n"
