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


#: a stand-in for a figure's PNG (the signature only)
_PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def unrendered_figures(monkeypatch):
    """The page without drawing its figures (about 5 s of CPU a page): the same figure
    names, each a stand-in PNG. The figures are drawn by tests/cli/test_run_report.py
    (``beaminfer run``, then ``beaminfer report``), which decodes them."""
    from beaminfer.report import html

    def names_only(idata, transits, post, truth, ppc):
        maps = [f"maps_{i}" for i in range(len(transits))]
        names = ["trace", "rank", "energy", "corner", *maps, "beam_contours", "ppc"]
        return {n: (_PNG, n) for n in names}

    monkeypatch.setattr(html, "_figures", names_only)


@pytest.mark.parametrize("r_hat,verdict", [(1.0, "converged:"), (1.2, "NOT converged")])
def test_report_from_products(tmp_path, r_hat, verdict, unrendered_figures):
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


def test_manifest_read_from_the_folder(tmp_path, unrendered_figures):
    from beaminfer.report.html import build_report

    manifest, _ = _products(tmp_path, r_hat=1.0)
    write_json_atomic(tmp_path / "manifest.json", manifest)
    assert build_report(tmp_path)[-1].is_file()
    assert json.loads((tmp_path / "manifest.json").read_text()) == manifest


def _window_json(d, *, truth: bool):
    at = {
        str(ell): {
            "bl2_median": m,
            "bl2_ci68": [0.99 * m, 1.01 * m],
            "bl2_ci95": [0.98 * m, 1.02 * m],
            "frac_err_bl2": 0.001 * ell / 100,
        }
        for ell, m in ((100, 0.84), (300, 0.21), (600, 0.0027), (651, 0.000997))
    }
    check = {"available": False, "source": "no scenario in the posterior"}
    if truth:
        check = {"available": True, "checked_up_to_l": 651, "outside_68": [3, 4, 5, 9]}
        check |= {"outside_95": [], "source": "Gaussian beam (closed form)"}
    doc = {
        "settings": {"lmax": 800, "sidelobe_fraction": 0.0, "sidelobe_rel_error": 0.3},
        "lmax": 800,
        "n_draws": 120,
        "bl2_floor": 1e-3,
        "l_bl2_floor": 651,
        "at_l": at,
        "eigenmodes": {"eigenvalues": [1.5e-4, 1.4e-6], "variance_fraction": [0.99, 0.0099]},
        "truth": check,
        "notes": ["input beam: test"],
        "outputs": ["window.fits", "window.json"],
    }
    write_json_atomic(d / "window.json", doc)
    return doc


def _budget_json(d):
    tb = {"median": 151.849, "sd": 1.53, "ci68": [150.33, 153.37], "ci95": [148.84, 154.85]}
    rows = [
        {"source": "beam", "label": "beam statistics", "parent": None, "input": "120 draws"}
        | {"share": 0.017, "sigma_pct": 0.13, "sigma_k": 0.2, "excluded": False},
        {"source": "r_k", "label": "r_k alone", "parent": "beam", "input": ""}
        | {"share": 0.019, "sigma_pct": 0.14, "sigma_k": 0.21, "excluded": False},
    ]
    target = {"target": "Jupiter I", "t_b_k": tb, "relative_error": 0.0101, "rows": rows}
    target |= {"truth_t_b_k": 152.0, "truth_in_ci68": True, "truth_in_ci95": True}
    doc = {"formula": "T_b = ...", "inputs": {"sidelobe_fraction": 0.0, "presets": ["paper"]}}
    doc |= {"targets": [target], "notes": ["f_sl = 0 from the data"]}
    write_json_atomic(d / "budget.json", doc)
    return doc


@pytest.mark.parametrize("truth", [True, False])
def test_headline_toc_budget_and_window_sections(tmp_path, truth, unrendered_figures):
    """From product files alone: the headline (T_b, its intervals, beam, verdicts), the
    table of contents, the T_b and budget tables, and the window section of window.json."""
    from beaminfer.report.html import SECTIONS, build_report

    manifest, _ = _products(tmp_path, r_hat=1.0)
    budget, window = _budget_json(tmp_path), _window_json(tmp_path, truth=truth)
    build_report(tmp_path, manifest=manifest)
    html = (tmp_path / REPORT).read_text()
    head = html[html.index('id="headline"') : html.index('id="toc"')]
    assert 'data-value="151.849"' in head and "T<sub>b</sub> = 151.8" in head
    assert "[150.3, 153.4] K" in head and "[148.8, 154.8] K" in head
    assert "inside the 68 % interval" in head and "σ = 14." in head
    assert '<span class="good">converged</span>' in head
    assert '<span class="good">consistent</span> (p = 0.4' in head  # ppc p = 0.4
    assert "l = 651" in head and "0.3 % at l = 300" in head
    toc = html[html.index('id="toc"') :]
    toc = toc[: toc.index("</nav>")]
    assert [s for s, _ in SECTIONS] == [
        h.split('"')[0] for h in toc.split('href="#')[1:]
    ]  # every section, in order
    for sid, _ in SECTIONS:
        assert f'id="{sid}"' in html
    assert "budget not available" not in html and "window function not available" not in html
    assert '<td data-lo="150.33" data-hi="153.37">[150.3, 153.4]</td>' in html  # T_b table
    assert '<span class="child">↳ r_k alone</span>' in html  # the budget rows, nested
    win = html[html.index('id="window-table"') :]
    win = win[: win.index("</table>")]
    for ell in ("100", "300", "600", "651"):
        a = window["at_l"][ell]
        assert f'<tr data-l="{ell}">' in win and f'data-value="{a["bl2_median"]!r}"' in win
        assert f'data-lo="{a["bl2_ci68"][0]!r}" data-hi="{a["bl2_ci68"][1]!r}"' in win
        assert f'data-value="{a["frac_err_bl2"]!r}"' in win
    assert 'data-value="0.99"' in html and 'data-value="0.0099"' in html  # variance shares
    assert '<a href="window.fits">window.fits</a>' in html
    if truth:
        assert 'outside the 68 % band: <span class="">4 of 652</span> multipoles (3–5, 9)' in html
        assert 'outside the 95 % band: <span class="good">0 of 652</span>' in html
    else:
        assert "Input beam unknown (no scenario in the posterior)" in html
    assert budget["targets"][0]["target"] in html


def test_missing_window_and_tension(tmp_path, unrendered_figures):
    """No window.json: a notice; a PPC p outside [0.025, 0.975] is flagged in the headline."""
    from beaminfer.report.html import build_report

    manifest, _ = _products(tmp_path, r_hat=1.0)
    ppc = json.loads((tmp_path / PPC).read_text()) | {"p_value": 0.001}
    write_ppc(tmp_path / PPC, ppc, force=True)
    build_report(tmp_path, manifest=manifest)
    html = (tmp_path / REPORT).read_text()
    assert "window function not available: no window.json in this run." in html
    assert '<span class="bad">in tension</span> (p = 0.001' in html
    assert "T<sub>b</sub>: no budget in this run" in html


def test_ranges_and_rounding():
    from beaminfer.report.cells import decimals_for, ranges, with_error

    assert ranges([]) == "none" and ranges([7, 3, 4, 5, 9, 10]) == "3–5, 7, 9–10"
    assert decimals_for(1.53) == 1 and decimals_for(0.013) == 3 and decimals_for(25.0) == 0
    assert with_error(14.00785, 0.01343) == "14.008 ± 0.013"
