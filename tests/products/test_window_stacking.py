"""The model-averaged (LOO-stacked) window: the mixture's bands against numpy, the CLI, errors."""

from __future__ import annotations

import json

import arviz as az
import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.products.combine.stacking import (
    mixture_counts,
    stack_windows,
    stacked_window_result,
)
from beaminfer.products.window.compute import BANDS
from beaminfer.products.window.products import window_result

LMAX = 520


def _posterior(tmp_path, name, sigma_mean, ll_shift, *, draws=100, files=("tod.nc",), seed=0):
    """A circular-beam posterior at the pole (sky sigma = sigma exactly) with per-ring loglik."""
    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(seed)
    base = np.random.default_rng(99).normal(-40.0, 3.0, 60)
    idata = az.from_dict(
        posterior={"sigma_arcmin": rng.normal(sigma_mean, 0.05, (2, draws))},
        log_likelihood={"obs_0": base + ll_shift + 0.3 * rng.standard_normal((2, draws, 60))},
        dims={"obs_0": ["ring_0"]},
    )
    attrs = idata.posterior.attrs
    attrs.update(model="circular", x_star_nominal=0.0, y_star_nominal=0.0, files=list(files))
    return write_posterior(idata, tmp_path / f"posterior_{name}.nc"), idata


def _bl(idata):
    """Each draw's B_l = exp(-l (l + 1) sigma^2 / 2), the circular Gaussian, in numpy."""
    sig = idata.posterior["sigma_arcmin"].values.reshape(-1) * RAD_PER_ARCMIN
    ell = np.arange(LMAX + 1)
    return np.exp(-0.5 * np.outer(sig**2, ell * (ell + 1)))


def _numpy_quantiles(x):
    qs = [0.5] + [q for _, lo, hi in BANDS for q in (lo, hi)]
    return np.quantile(x**2, qs, axis=0)


def _bl2_bands(stats):
    q = stats.bl2
    return np.array([q["median"], q["lo68"], q["hi68"], q["lo95"], q["hi95"]])


def test_mixture_quantiles_equal_an_independent_numpy_mixture(tmp_path):
    """Weights (1/2, 1/2), 400 mixture draws: model A (200 draws) once each, model B (100
    draws) twice each; the bands are numpy's quantiles of that concatenation."""
    pa, ia = _posterior(tmp_path, "a", 20.0, 0.0, draws=100, seed=1)
    pb, ib = _posterior(tmp_path, "b", 20.8, 0.0, draws=50, seed=2)
    res = stacked_window_result([pa, pb], [0.5, 0.5], lmax=LMAX, n_total=400)
    ref = np.concatenate([_bl(ia), _bl(ib), _bl(ib)])
    np.testing.assert_allclose(_bl2_bands(res.stats), _numpy_quantiles(ref), rtol=1e-12)
    assert res.n_draws == 400
    st = res.settings["stacking"]
    assert st["weights"] == [0.5, 0.5] and st["mixture_draws_per_model"] == [200, 200]
    # the mixture's 95 % band spans both models' medians, wider than either alone
    alone = [window_result([p], lmax=LMAX).stats.bl2 for p in (pa, pb)]
    at = 400
    lo, hi = res.stats.bl2["lo95"][at], res.stats.bl2["hi95"][at]
    assert lo < min(a["median"][at] for a in alone) < max(a["median"][at] for a in alone) < hi
    assert hi - lo > 2 * max(a["hi95"][at] - a["lo95"][at] for a in alone)


def test_weight_one_gives_exactly_the_single_model(tmp_path):
    pa, _ = _posterior(tmp_path, "a", 20.0, 0.0, seed=1)
    pb, _ = _posterior(tmp_path, "b", 20.8, 0.0, seed=2)
    one = window_result([pb], lmax=LMAX).stats
    res = stacked_window_result([pa, pb], [0.0, 1.0], lmax=LMAX).stats
    np.testing.assert_array_equal(_bl2_bands(res), _bl2_bands(one))
    np.testing.assert_array_equal(res.bl["median"], one.bl["median"])
    np.testing.assert_allclose(res.eigenvalues, one.eigenvalues, rtol=1e-10)


def test_counts_and_subsets_are_deterministic():
    """Largest remainder: w N = (33.3, 66.7) -> (33, 67); a seeded subset, the same twice."""
    assert mixture_counts([1 / 3, 2 / 3], 100).tolist() == [33, 67]
    assert mixture_counts([0.25, 0.25, 0.5], 3).tolist() == [1, 1, 1]  # remainders .75 .75 .5
    bls = [np.random.default_rng(k).random((50, 4)) for k in range(2)]
    a, ca = stack_windows(bls, [0.3, 0.7], 60, seed=4)
    b, _ = stack_windows(bls, [0.3, 0.7], 60, seed=4)
    np.testing.assert_array_equal(a, b)
    assert ca.tolist() == [18, 42] and a.shape == (60, 4)
    rows = {tuple(r) for r in a[:18]}
    assert len(rows) == 18 and rows <= {tuple(r) for r in bls[0]}


def test_cli_stack_weights_by_loo_and_records_them(tmp_path, capsys):
    """``--stack``: the weights are arviz's stacking weights of the two posteriors."""
    from beaminfer.cli import main
    from beaminfer.products.compare import compare_posteriors

    pa, ia = _posterior(tmp_path, "a", 20.0, 0.0, seed=1)
    pb, ib = _posterior(tmp_path, "b", 20.8, 0.02, seed=2)
    ia.posterior.attrs["model"] = "elliptical"  # distinct names for the table
    table = compare_posteriors([("a", ia), ("b", ib)]).table
    out = tmp_path / "w"
    assert (
        main(["window", str(pa), str(pb), "--stack", "--lmax", str(LMAX), "--out", str(out)]) == 0
    )
    js = json.loads((out / "window.json").read_text())
    st = js["settings"]["stacking"]
    assert st["weights_from"].startswith("LOO stacking")
    want = np.array([table.loc["a", "weight"], table.loc["b", "weight"]])
    np.testing.assert_allclose(st["weights"], want / want.sum(), atol=1e-9)
    assert any(n.startswith("model-averaged by LOO stacking: weights") for n in js["notes"])
    assert [r["path"] for r in js["inputs"]] == [str(pa), str(pb)]


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("files", "same TODs"),
        ("sum", "sum to 1"),
        ("negative", ">= 0"),
        ("count", "3 stacking weights for 2 models"),
        ("one", "at least two"),
    ],
)
def test_bad_input_is_refused_and_nothing_is_written(tmp_path, case, match):
    from beaminfer.products.combine.stacking import stacked_window_products

    pa, _ = _posterior(tmp_path, "a", 20.0, 0.0, seed=1)
    other = ("other_tod.nc",) if case == "files" else ("tod.nc",)
    pb, _ = _posterior(tmp_path, "b", 20.8, 0.0, seed=2, files=other)
    weights = {
        "files": [0.5, 0.5],
        "sum": [0.5, 0.6],
        "negative": [1.5, -0.5],
        "count": [0.2, 0.3, 0.5],
        "one": [1.0],
    }[case]
    paths = [pa] if case == "one" else [pa, pb]
    out = tmp_path / "out"
    with pytest.raises(BeamInferError, match=match) as exc:
        stacked_window_products(paths, out, weights, lmax=LMAX)
    assert "\n" not in str(exc.value)
    assert not out.exists()


def test_stacked_window_in_a_run_directory_and_the_report_says_so(tmp_path):
    """The stacked window's products and the report's window section naming the weights
    (``run --model auto`` writes the envelope instead: tests/products/test_window_envelope.py)."""
    from beaminfer.products.combine.stacking import stacked_window_products
    from beaminfer.report.results import window_section

    pa, ia = _posterior(tmp_path, "a", 20.0, 0.0, seed=1)
    pb, _ = _posterior(tmp_path, "b", 20.8, 0.01, seed=2)
    out = tmp_path / "run"
    out.mkdir()
    stacked_window_products([pa, pb], out, lmax=LMAX, n_modes=3, seed=0, force=True)
    js = json.loads((out / "window.json").read_text())
    assert js["settings"]["stacking"]["posteriors"] == [str(pa), str(pb)]
    text = window_section(out)
    assert "Model-averaged by LOO stacking: weights circular" in text
