"""The statistics of benchmarks/window_calibration.py (the window SBC of issue 17)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "window_calibration.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("window_calibration", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_stacking_weights_are_the_fractions_of_points_each_model_alone_predicts(bench):
    """Models that each predict a disjoint set of points (density 1 there, e^-60 elsewhere):
    the stacking optimum sum_i log sum_k w_k p_ki is w_k = n_k / n (Lagrange)."""
    n_k = (5, 12, 3)
    loo = np.full((3, sum(n_k)), -60.0)
    start = 0
    for k, n in enumerate(n_k):
        loo[k, start : start + n] = 0.0
        start += n
    w = bench.stacking_weights(loo)
    assert w == pytest.approx(np.array(n_k) / sum(n_k), abs=1e-5)
    assert bench.stacking_weights(loo[:1]) == pytest.approx([1.0])


def test_stacking_weights_match_arviz_compare(bench):
    """The weights re-fitted on a subset of models are ArviZ's stacking weights."""
    import arviz as az

    rng = np.random.default_rng(3)
    loos = {}
    for name, shift in (("a", 0.0), ("b", 0.4), ("c", -0.3)):
        ll = rng.normal(-1.0 + shift * rng.standard_normal(40), 0.3, size=(2, 200, 40))
        idata = az.from_dict(log_likelihood={"y": ll}, posterior={"mu": rng.normal(size=(2, 200))})
        loos[name] = az.loo(idata, pointwise=True)
    table = az.compare(loos, ic="loo", method="stacking", scale="log")
    loo_i = np.array([np.asarray(loos[n].loo_i) for n in "abc"])
    w = bench.stacking_weights(loo_i)
    assert w == pytest.approx([table.loc[n, "weight"] for n in "abc"], abs=2e-3)


def test_band_check_and_z_of_a_known_posterior(bench):
    """z and coverage of normal draws around a known truth; the misses' runs and widths."""
    rng = np.random.default_rng(0)
    ell = np.arange(601)
    truth = np.exp(-ell * (ell + 1) * 1e-5)
    sd = 0.01 * truth
    shift = np.where((ell >= 100) & (ell <= 150), 3.0, 0.5)  # truth - mean in sd units
    draws = truth - shift * sd + sd * rng.standard_normal((20000, ell.size))
    rec = bench.model_record(draws, truth)
    assert rec["z"]["100"] == pytest.approx(3.0, abs=0.05)
    assert rec["z"]["300"] == pytest.approx(0.5, abs=0.05)
    assert rec["in95"] == {str(x): x != 100 for x in bench.CHECK_L}
    assert rec["in68"]["300"] and not rec["in68"]["100"]
    assert rec["band95"]["outside_ranges"] == [[100, 150]]
    assert rec["band95"]["outside"] == 51
    assert rec["band95"]["mean_half_width_rel"] == pytest.approx(0.0196, rel=0.02)


def test_simultaneous_band_holds_the_level_of_draws_at_every_l(bench):
    """One mode (all l move together): c is the pointwise 1.96; independent l: c solves
    (2 Phi(c) - 1)^n = 0.95, and 95 % of fresh draws lie inside at every l."""
    from scipy.stats import norm

    rng = np.random.default_rng(1)
    n_l, n = 31, 40000
    base = np.linspace(1.0, 0.5, n_l)
    one = base + 0.01 * base * rng.standard_normal((n, 1))
    one[:, 0] = 1.0  # B_0 = 1
    lo, hi = bench.simultaneous_band(one)
    assert (hi - base)[1:] / (0.01 * base[1:]) == pytest.approx(1.96, abs=0.04)
    assert lo[0] == hi[0] == 1.0
    indep = base + 0.01 * rng.standard_normal((n, n_l))
    lo, hi = bench.simultaneous_band(indep)
    c = norm.ppf((1 + 0.95 ** (1 / n_l)) / 2)
    assert (hi - np.median(indep, axis=0)) / 0.01 == pytest.approx(c, abs=0.05)
    fresh = base + 0.01 * rng.standard_normal((20000, n_l))
    inside = np.all((fresh >= lo) & (fresh <= hi), axis=1).mean()
    assert inside == pytest.approx(0.95, abs=0.01)
