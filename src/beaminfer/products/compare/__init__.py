"""Model comparison of beam posteriors by PSIS-LOO (leave one ring out).

The rings (pointing periods) are the independent pieces of a transit: the posterior's
``log_likelihood`` group holds each ring's summed log-likelihood (``obs_<i>``, dims
chain, draw, ring_<i>), and ArviZ's PSIS-LOO (:func:`arviz.loo`, :func:`arviz.compare`)
estimates the expected log predictive density of a left-out ring, with Pareto-k
diagnostics of the importance weights.

- `beaminfer.products.compare.read`: posteriors to (name, InferenceData) with one
  pointwise variable (``rings``) over every transit's rings;
- `beaminfer.products.compare.compute`: the comparison table and :func:`select_model`;
- `beaminfer.products.compare.agreement`: the derived products (window B_l^2, r_k Omega)
  whose agreement the selection rule checks;
- `beaminfer.products.compare.output`: compare.csv and compare.json.
"""

from beaminfer.products.compare.compute import (
    DSE_FACTOR,
    PARETO_K_MAX,
    Comparison,
    compare_posteriors,
    format_table,
    select_model,
)
from beaminfer.products.compare.output import OUTPUT_NAMES, compare_files, write_compare
from beaminfer.products.compare.read import complexity, model_name, pointwise

__all__ = [
    "DSE_FACTOR",
    "OUTPUT_NAMES",
    "PARETO_K_MAX",
    "Comparison",
    "compare_files",
    "compare_posteriors",
    "complexity",
    "format_table",
    "model_name",
    "pointwise",
    "select_model",
    "write_compare",
]
