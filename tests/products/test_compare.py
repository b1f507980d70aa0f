"""PSIS-LOO model comparison (leave one ring out) and ``beaminfer compare``."""

from __future__ import annotations

import json
import math
import time

import arviz as az
import numpy as np
import pytest
from helpers import map_fit, shared_transit

from beaminfer.errors import BeamInferError
from beaminfer.products.compare import compare_posteriors, select_model
from beaminfer.products.compare.compute import CONSTANT_RING_NATS


def _posterior(model, ll, extra_rings=0, seed=0):
    """An InferenceData of a model with a given (chain, draw, ring) log-likelihood."""
    rng = np.random.default_rng(seed)
    if extra_rings:  # rings the beam does not reach: the same constant in every draw
        const = np.broadcast_to(-3.0, (*ll.shape[:2], extra_rings))
        ll = np.concatenate([ll, const], axis=-1)
    idata = az.from_dict(
        posterior={"log_sigma": rng.normal(size=ll.shape[:2])},
        log_likelihood={"obs_0": ll},
        dims={"obs_0": ["ring_0"]},
    )
    idata.posterior.attrs["model"] = model
    idata.posterior.attrs["pointing"] = 0
    return idata


def _gaussian_ll(mean_per_ring, shape=(2, 300), scale=0.3, seed=0):
    rng = np.random.default_rng(seed)
    return mean_per_ring + scale * rng.standard_normal((*shape, mean_per_ring.size))


def test_loo_prefers_the_better_model_and_the_rule_keeps_the_richest_equal_one():
    rng = np.random.default_rng(5)
    base = rng.normal(-50, 5, 120)
    # hermite4 better by 1 nat on every ring: d_loo ~ 120, dse ~ small
    good = {
        "elliptical": _posterior("elliptical", _gaussian_ll(base, seed=1), extra_rings=30),
        "hermite4": _posterior("hermite4", _gaussian_ll(base + 1.0, seed=2), extra_rings=30),
    }
    comp = compare_posteriors(list(good.items()))
    t = comp.table
    assert list(t.index) == ["hermite4", "elliptical"]
    assert t.loc["elliptical", "elpd_diff"] > 4 * t.loc["elliptical", "dse"]
    assert comp.selected == "hermite4"
    # the constant rings are left out (ArviZ would give them k = inf), and counted
    assert int(t.loc["hermite4", "n_rings"]) == 120
    assert int(t.loc["hermite4", "n_rings_constant"]) == 30
    assert np.isfinite(t["max_pareto_k"]).all()
    # an equally good richer model: the rule keeps the richer one whatever their elpd order
    tie = {
        "elliptical": _posterior("elliptical", _gaussian_ll(base, seed=3)),
        "hermite4": _posterior("hermite4", _gaussian_ll(base + 0.002, seed=4)),
    }
    comp = compare_posteriors(list(tie.items()))
    assert comp.table.index[0] == "hermite4"
    assert comp.table.loc["elliptical", "elpd_diff"] < 2 * comp.table.loc["elliptical", "dse"]
    assert comp.selected == "hermite4"
    assert select_model(comp.table) == "hermite4"
    assert comp.agreement["loo_equivalent"] == ["elliptical", "hermite4"]
    # these posteriors have no beam draws: no derived products, nothing checked
    assert "needs the coefficients" in comp.agreement["models"]["hermite4"]["unavailable"]
    assert comp.agreement["interchangeable"] == ["hermite4"]
    lower = {
        "elliptical": _posterior("elliptical", _gaussian_ll(base + 0.002, seed=3)),
        "hermite4": _posterior("hermite4", _gaussian_ll(base, seed=4)),
    }
    comp = compare_posteriors(list(lower.items()))
    assert comp.table.index[0] == "elliptical" and comp.selected == "hermite4"


def test_compare_refuses_different_data_and_a_single_posterior():
    a = _posterior("elliptical", _gaussian_ll(np.zeros(10)))
    b = _posterior("hermite3", _gaussian_ll(np.zeros(12)))
    with pytest.raises(BeamInferError, match="different data"):
        compare_posteriors([("elliptical", a), ("hermite3", b)])
    with pytest.raises(BeamInferError, match="at least two"):
        compare_posteriors([("elliptical", a)])
    assert CONSTANT_RING_NATS < 1e-3


def test_compare_command_prints_the_table_and_writes_csv_and_json(tmp_path, capsys):
    from beaminfer.cli import main
    from beaminfer.formats.files import sha256_file
    from beaminfer.formats.posterior import write_posterior

    base = np.random.default_rng(0).normal(-40, 3, 60)
    paths = []
    for k, (name, shift) in enumerate((("elliptical", 0.0), ("hermite3", 0.5))):
        p = tmp_path / f"posterior_{name}.nc"
        write_posterior(_posterior(name, _gaussian_ll(base + shift, seed=k)), p)
        paths.append(p)
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, paths), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for word in ("elpd_loo", "d_loo", "dse", "weight", "p_loo", "max k", "selected: hermite3"):
        assert word in text
    csv = (out / "compare.csv").read_text().splitlines()
    assert csv[0].startswith("model,rank,elpd_loo,se,elpd_diff,dse,weight,p_loo,warning")
    assert csv[1].startswith("hermite3,")
    rec = json.loads((out / "compare.json").read_text())
    assert rec["selected"] == "hermite3" and rec["beaminfer_version"]
    assert [i["sha256"] for i in rec["inputs"]] == [sha256_file(p) for p in paths]
    assert len(rec["pareto_k"]["elliptical"]) == 60
    # existing outputs are refused (one-line error, exit 2) unless --force
    assert main(["compare", *map(str, paths), "--out", str(out)]) == 2
    assert main(["compare", *map(str, paths), "--out", str(out), "--force"]) == 0


# -- NUTS on simulated transits (short chains: 2 x (150 + 200)) ------------------------------
def _nuts(tod, kind):
    from beaminfer.infer.sample import run_nuts, to_inference_data

    model, fit = map_fit(tod, kind)
    t0 = time.perf_counter()
    res, info = run_nuts(
        model, chains=2, warmup=150, draws=200, seed=3, progress=False, map_result=fit
    )
    info["wall_s"] = time.perf_counter() - t0
    return model, fit, to_inference_data(model, res, info)


@pytest.fixture(scope="module")
def gaussian_tod(sim_dir):
    return shared_transit(sim_dir, "gaussian")


@pytest.fixture(scope="module")
def realistic_tod(sim_dir):
    return shared_transit(sim_dir, "realistic")


@pytest.mark.slow
def test_gaussian_input_loo_does_not_prefer_hermite(gaussian_tod):
    runs = {k: _nuts(gaussian_tod, k) for k in ("elliptical", "hermite4")}
    model, _, idata = runs["hermite4"]
    post = idata.posterior
    coeffs = [n for n in model.beam_names if n.startswith("a")]
    assert len(coeffs) == 9
    for name in coeffs:  # each extra coefficient within 3 posterior sd of 0
        assert abs(float(post[name].mean())) < 3.0 * float(post[name].std())
    comp = compare_posteriors([(k, r[2]) for k, r in runs.items()])
    t = comp.table
    # the true model is never worse by LOO: it is the best or within 2 dse of it
    assert t.loc["elliptical", "elpd_diff"] <= 2.0 * t.loc["elliptical", "dse"]
    h4_equal = t.loc["hermite4", "elpd_diff"] <= 2.0 * t.loc["hermite4", "dse"]
    assert comp.selected == ("hermite4" if h4_equal else "elliptical")
    if h4_equal:  # the elliptical's window and flux lie inside hermite4's intervals
        assert comp.agreement["models"]["elliptical"]["agrees"]


@pytest.mark.slow
def test_physical_optics_beam_loo_prefers_hermite4(realistic_tod):
    from beaminfer.infer.ppc import ppc

    runs = {k: _nuts(realistic_tod, k) for k in ("elliptical", "hermite4")}
    comp = compare_posteriors([(k, r[2]) for k, r in runs.items()])
    t = comp.table
    assert t.index[0] == "hermite4" and comp.selected == "hermite4"
    assert t.loc["elliptical", "elpd_diff"] > 4.0 * t.loc["elliptical", "dse"]
    assert runs["elliptical"][1]["chi2_dof"] > 1.3
    assert abs(runs["hermite4"][1]["chi2_dof"] - 1.0) < 0.01
    model, _, idata = runs["hermite4"]
    p = ppc(model, idata.posterior, n=100)["p_value"]
    assert 0.05 < p < 0.95
    m0, _, i0 = runs["elliptical"]
    assert ppc(m0, i0.posterior, n=100)["p_value"] < 0.01


# -- the selection rule's derived-product check (products.compare.agreement) ---------------------
def _beam_posterior(model, ll, sigma_arcmin, sd_arcmin, r_k_mk=35.0, seed=0):
    """A circular beam on the telescope axis (r = 1, x* = y* = 0) as an ``elliptical`` or a
    ``hermite3`` posterior (all coefficients 0), with draws of sigma and r_k."""
    rng = np.random.default_rng(seed)
    shape = ll.shape[:2]
    post = {
        "sigma_arcmin": rng.normal(sigma_arcmin, sd_arcmin, shape),
        "r": np.ones(shape),
        "eps_deg": np.zeros(shape),
        "x_star": np.zeros(shape),
        "y_star": np.zeros(shape),
        "r_k_mk": rng.normal(r_k_mk, 0.01, shape),
    }
    if model == "hermite3":
        post |= {k: np.zeros(shape) for k in ("a30", "a21", "a12", "a03")}
    idata = az.from_dict(posterior=post, log_likelihood={"obs_0": ll}, dims={"obs_0": ["ring_0"]})
    idata.posterior.attrs.update({"model": model, "pointing": 0})
    return idata


@pytest.mark.parametrize("case", ["same", "wider", "brighter"])
def test_the_richest_model_is_kept_and_the_simpler_ones_agreement_recorded(case):
    """Two LOO-equivalent models of a circular Gaussian beam: hermite3 (the richer) is kept;
    the record says the elliptical agrees when its medians lie inside hermite3's 95 %
    intervals, and not when its B_l^2 (a narrower beam) or its r_k Omega (a brighter
    planet) does not."""
    from beaminfer.products.compare import format_table
    from beaminfer.products.compare.compute import choose

    base = np.random.default_rng(5).normal(-50, 5, 120)
    n = 601  # 2.5, 50 and 97.5 % points fall on draws: quantiles commute with B_l^2(sigma)
    ll_a, ll_b = (_gaussian_ll(base + d, shape=(1, n), seed=s) for d, s in ((0, 3), (0.002, 4)))
    sig_ref = {"same": 14.0, "wider": 14.3, "brighter": 14.0}[case]
    simple = _beam_posterior("elliptical", ll_a, 14.0, 0.01, 36.05 if case == "brighter" else 35.0)
    # the wider reference beam sees a fainter planet: the same flux r_k Omega (~ r_k sigma^2)
    ref = _beam_posterior("hermite3", ll_b, sig_ref, 0.05, 35.0 * (14.0 / sig_ref) ** 2, seed=1)
    comp = compare_posteriors([("elliptical", simple), ("hermite3", ref)])
    t = comp.table
    assert t.loc["elliptical", "elpd_diff"] <= 2 * t.loc["elliptical", "dse"]  # LOO-equivalent
    assert choose(t)[0] == "hermite3"  # a bare table: the same rule
    rec = comp.agreement["models"]["elliptical"]
    assert comp.agreement["reference"] == "hermite3"
    # independently: B_l^2 = exp(-l (l + 1) sigma^2) of each draw, so the reference's band
    # is that of its sigma quantiles, and 1e-3 is reached where l (l + 1) sigma_med^2 = ln 1e3
    s_ref = np.quantile(ref.posterior["sigma_arcmin"].values, [0.025, 0.5, 0.975]) * math.pi
    s_ref /= 180 * 60
    ell = np.arange(2000)
    floor = int(np.argmax(ell * (ell + 1) * s_ref[1] ** 2 >= math.log(1e3)))
    assert rec["l_checked"] == [1, floor]
    s_med = float(np.median(simple.posterior["sigma_arcmin"].values)) * math.pi / (180 * 60)
    inside = s_ref[0] <= s_med <= s_ref[2]
    assert rec["bl2_outside"] == (0 if inside else floor)
    assert inside == (case != "wider")
    assert rec["flux_outside"] == (case == "brighter")
    if case == "brighter":
        assert rec["flux_rel_diff"][0] == pytest.approx(0.03, abs=0.005)
    assert comp.selected == select_model(comp) == "hermite3"
    assert comp.agreement["loo_equivalent"] == ["elliptical", "hermite3"]
    assert comp.agreement["interchangeable"] == (
        ["elliptical", "hermite3"] if case == "same" else ["hermite3"]
    )
    assert ("differs" in format_table(comp)) == (case != "same")
