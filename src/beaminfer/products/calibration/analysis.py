"""The statistics of a calibration ensemble: rank uniformity, ECDF bands and coverages.

:func:`analyse` turns the per-simulation records of ``beaminfer validate`` (ranks of the
true values among the thinned draws, and whether each interval held the truth) into the
per-parameter tests and verdicts that the validation page (:mod:`beaminfer.report.validation`)
renders.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from beaminfer.products.calibration import ranks as rk
from beaminfer.products.calibration.config import INTERVALS, EnsembleConfig, param_names

P_FAIL = 0.01  # a parameter fails when its chi2 p-value or its 95 % coverage test is below this


def analyse(cfg: EnsembleConfig, results: list[dict]) -> dict:
    """Per-parameter uniformity tests, ECDF band checks and coverages of the ensemble.

    Every simulation that ran enters the statistics, converged or not; the
    counts of unconverged and failed simulations are reported beside them.
    """
    ok = [r for r in results if r["status"] == "ok"]
    out = {
        "n_sims": len(results),
        "n_ok": len(ok),
        "n_failed": len(results) - len(ok),
        "n_unconverged": sum(1 for r in ok if not r["converged"]),
        "params": {},
    }
    chi2_sum, dof_sum = 0.0, 0
    tail_sum, tail_dof = 0.0, 0
    cov95 = []
    for name in param_names(cfg.model):
        r = np.array([s["params"][name]["rank"] for s in ok], dtype=int)
        u2 = rk.chi2_uniformity(r, cfg.n_ranks)
        chi2_sum += u2["chi2"] if r.size else 0.0
        dof_sum += u2["dof"] if r.size else 0
        tails = rk.chi2_uniformity(r, cfg.n_ranks, edges=rk.tail_edges(cfg.n_ranks))
        tail_sum += tails["chi2"] if r.size else 0.0
        tail_dof += tails["dof"] if r.size else 0
        cov95 += [s["params"][name]["inside"]["0.95"] for s in ok]
        cov = {}
        for p in INTERVALS:
            c = rk.coverage([s["params"][name]["inside"][f"{p:.2f}"] for s in ok])
            c["p_value"] = rk.coverage_p_value(c["k"], c["n"], p)
            cov[f"{p:.2f}"] = c
        outside = rk.outside_band(r, cfg.n_ranks) if r.size else False
        passed = (
            r.size > 0
            and u2["p_value"] >= P_FAIL
            and cov["0.95"]["p_value"] >= P_FAIL
            and not outside
        )
        out["params"][name] = {
            "chi2": u2,
            "tail_chi2": tails,
            "outside_ecdf_band": outside,
            "coverage": cov,
            "verdict": "calibrated" if passed else "miscalibrated",
        }
    out["pooled_chi2"] = {
        "chi2": chi2_sum,
        "dof": dof_sum,
        "p_value": float(stats.chi2.sf(chi2_sum, dof_sum)) if dof_sum else math.nan,
    }
    out["pooled_tail_chi2"] = {
        "chi2": tail_sum,
        "dof": tail_dof,
        "p_value": float(stats.chi2.sf(tail_sum, tail_dof)) if tail_dof else math.nan,
    }
    c = rk.coverage(cov95)
    c["p_value"] = rk.coverage_p_value(c["k"], c["n"], 0.95)
    out["pooled_coverage_95"] = c
    wall = [r["wall_s"] for r in results]
    out["mean_wall_s_per_sim"] = float(np.mean(wall)) if wall else math.nan
    return out


__all__ = ["P_FAIL", "analyse"]
