"""The run report rendered from a small set of product files, without a run or a model."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.formats.files import write_json_atomic
from beaminfer.formats.posterior import write_posterior
from beaminfer.formats.products import (
    PPC,
    REPORT,
    product_stem,
    sample_paths,
    write_map_model,
    write_ppc,
)

TRUTH = {"sigma_arcmin": 14.0, "r": 1.3, "eps_deg": 10.0, "x_star": -0.05, "y_star": 0.08}
SCALAR = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")


def _products(d, *, r_hat: float):
    """Write fit, summary, Fisher, posterior, MAP model and PPC products into ``d``."""
    import arviz as az

    rng = np.random.default_rng(0)
    sp = sample_paths(d, product_stem("elliptical"))
    post = {k: TRUTH[k] + 0.01 * abs(TRUTH[k]) * rng.standard_normal((2, 60)) for k in SCALAR}
    post["r_k_mk"] = 5.0 + 0.1 * rng.standard_normal((2, 60, 1))
    stats = {"diverging": np.zeros((2, 60), bool), "energy": rng.standard_normal((2, 60))}
    write_posterior(az.from_dict(posterior=post, sample_stats=stats), sp["posterior"])
    params, summary, fisher = {}, {}, {}
    for k in (*SCALAR, "r_k_mk"):
        a = np.asarray(post[k]).reshape(120, -1)
        multi = k == "r_k_mk"
        params[k] = {
            "value": a.mean(0).tolist() if multi else float(a.mean()),
            "error": a.std(0).tolist() if multi else float(a.std()),
        }
        fisher[k] = {"error": params[k]["error"]}
        key = f"{k}[0]" if multi else k
        summary[key] = {"mean": float(a[:, 0].mean()), "sd": float(a[:, 0].std())}
        summary[key].update({"hdi_3%": float(a.min()), "hdi_97%": float(a.max())})
        summary[key].update({"r_hat": r_hat, "ess_bulk": 900.0, "ess_tail": 800.0})
    fit = {"params": params, "chi2": 101.0, "dof": 100.0, "chi2_dof": 1.01, "n_data": 106}
    diag = {"divergences": 0, "max_r_hat": r_hat, "min_ess_bulk": 900.0, "min_ess_tail": 800.0}
    write_json_atomic(sp["fit"], fit)
    write_json_atomic(sp["fisher"], {"reported": fisher})
    write_json_atomic(sp["summary_json"], {"parameters": summary, "diagnostics": diag})
    g = np.linspace(-90, 90, 19) * RAD_PER_ARCMIN
    gx, gy = (v.ravel() for v in np.meshgrid(TRUTH["x_star"] + g, TRUTH["y_star"] + g))
    r2 = (gx - TRUTH["x_star"]) ** 2 + (gy - TRUTH["y_star"]) ** 2
    model = 5.0 * np.exp(-0.5 * r2 / (14 * RAD_PER_ARCMIN) ** 2)
    obs = model + 0.1 * rng.standard_normal(model.size)
    t = SimpleNamespace(n=model.size, x_t=gx, y_t=gy, obs_mk=obs, sigma_mk=0.1, event="Jupiter I")
    write_map_model(sp["map_model"], [t], [model], {**TRUTH, "r_k_mk": [5.0]})
    chi2 = rng.chisquare(106, (2, 50))
    write_ppc(
        d / PPC,
        {"n_draws": 50, "n_data": 106, "p_value": 0.4, "chi2_obs": chi2[0].tolist()}
        | {"chi2_rep": chi2[1].tolist(), "chi2_obs_mean": 106.0, "chi2_rep_mean": 106.5},
    )
    settings = {"model": "elliptical", "pointing": False, "smearing": False}
    return {"settings": settings, "scenario_name": "tiny", "files": []}, fit


@pytest.mark.parametrize("r_hat,verdict", [(1.0, "converged:"), (1.2, "NOT converged")])
def test_report_from_products(tmp_path, r_hat, verdict):
    from beaminfer.report.html import build_report

    manifest, fit = _products(tmp_path, r_hat=r_hat)
    written = build_report(tmp_path, manifest=manifest)
    assert written[-1] == tmp_path / REPORT
    names = {p.name for p in written}
    assert {"trace.png", "corner.png", "maps_0.png", "beam_contours.png", "ppc.png"} <= names
    html = (tmp_path / REPORT).read_text()
    assert verdict in html and "R-hat ≤ 1.01, ESS ≥ 400" in html
    assert "budget not available" in html
    for k in SCALAR:  # every MAP value, exactly, in its data-value
        assert f'data-value="{fit["params"][k]["value"]!r}"' in html
    assert f'data-value="{TRUTH["sigma_arcmin"]!r}"' in html  # the input column
    r_hat_cell = f'<td class="{"bad" if r_hat > 1.01 else "good"}" data-value="{r_hat!r}">'
    assert r_hat_cell in html


def test_manifest_read_from_the_folder(tmp_path):
    from beaminfer.report.html import build_report

    manifest, _ = _products(tmp_path, r_hat=1.0)
    write_json_atomic(tmp_path / "manifest.json", manifest)
    assert build_report(tmp_path)[-1].is_file()
    assert json.loads((tmp_path / "manifest.json").read_text()) == manifest
