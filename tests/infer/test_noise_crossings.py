"""The full-rate crossings' likelihood against the exact O(N) one (issue 29).

The TODs are continuous-scan transits with 1/f noise from :mod:`psd_synthesis` (a
documented spectral synthesis, not beaminfer's simulator), their noise estimated by
``beaminfer noise``'s Welch-Whittle fit.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from psd_synthesis import continuous_transit
from scipy.stats import multivariate_normal

from beaminfer.errors import BeamInferError
from beaminfer.infer import noise_cov, noise_crossings
from beaminfer.infer.fit import fit_map, truth_vector
from beaminfer.infer.products import build_model
from beaminfer.products.noise import estimate_dataset

RADIUS = math.radians(6 * 14.0 * math.sqrt(1.15) / 60.0)


def _estimate(ds):
    data, est = estimate_dataset(ds, RADIUS)
    return ("welch", {"estimate": dataclasses.asdict(est), "selection": data.selection()})


def test_one_crossing_given_everything_is_the_exact_conditional():
    """With the whole rest as context, a crossing's block is ln p(r) - ln p(r_P) exactly."""
    rate = 8.0
    t = np.arange(400) / rate
    spec = noise_cov.NoiseSpec(0.5, 0.5, 1.2, rate, 1.0 / 50.0, 1, 60.0, "imported")
    cov = noise_crossings.raw_covariance(spec, t)
    assert np.allclose(cov, noise_cov.ring_block_covariance(spec, t))
    r = np.random.default_rng(0).multivariate_normal(np.zeros(t.size), cov)
    kept = np.arange(180, 196)
    rest = np.setdiff1d(np.arange(t.size), kept)
    blocks = noise_crossings.crossing_whiteners(spec, t, kept, r, near=400, far=0, context_s=1e3)
    assert np.count_nonzero(blocks["w_count"]) == 1  # one crossing, in padded rows
    assert blocks["w_inv"].shape[1:] == (16, 16)
    ours = float(noise_cov.block_loglike(blocks, r[kept])[0])
    joint = multivariate_normal(np.zeros(t.size), cov).logpdf(r)
    marginal = multivariate_normal(np.zeros(rest.size), cov[np.ix_(rest, rest)]).logpdf(r[rest])
    assert ours == pytest.approx(joint - marginal, abs=1e-6)
    assert ours == pytest.approx(
        noise_crossings.conditional_loglike_dense(cov, r, kept, rest), abs=1e-6
    )
    # the sampler's form: the precision's quadratic (one product, its own derivative)
    # and the samples laid out block by block equal the whitened form and its gradient
    no_prec = {k: v for k, v in blocks.items() if k != "w_prec"}
    laid = {k: v for k, v in blocks.items() if k != "w_index"}
    rk = jnp.asarray(r[kept])
    layout = np.where(blocks["w_mask"] > 0, r[kept][blocks["w_index"]], 0.0).ravel()
    for form, x in ((no_prec, rk), (laid, jnp.asarray(layout))):
        assert float(jnp.sum(noise_cov.block_loglike(form, x))) == pytest.approx(ours, abs=1e-9)
    grads = [
        jax.grad(lambda x, f=f: jnp.sum(noise_cov.block_loglike(f, x)))(rk)
        for f in (blocks, no_prec)
    ]
    assert np.allclose(grads[0], grads[1], rtol=1e-10, atol=1e-12)
    assert np.abs(grads[0]).max() > 0
    # two crossings 104 off-beam samples apart: two blocks when that screens them
    # (screen 50), one block when it does not (screen 192, the default); too long a
    # block is refused
    two = np.r_[kept, np.arange(300, 310)]
    split = noise_crossings.crossing_whiteners(spec, t, two, r, screen=50)
    assert np.count_nonzero(split["w_count"]) == 2
    merged = noise_crossings.crossing_whiteners(spec, t, two, r)
    assert np.count_nonzero(merged["w_count"]) == 1 and merged["w_count"][0] == two.size
    with pytest.raises(noise_crossings.CrossingsTooLong):
        noise_crossings.crossing_whiteners(spec, t, two, r, max_block=20)
    # no sample kept is an error
    with pytest.raises(BeamInferError):
        noise_crossings.crossing_whiteners(spec, t, np.array([], int), r)


def test_crossings_posterior_matches_the_exact_series():
    """MAP + Laplace: means within 0.2 sd, sds within 5 % of the exact O(N) likelihood's."""
    ds = continuous_transit(42, f_knee_hz=1.0, n_circles=20, step_arcmin=12.0)
    model = build_model([ds], "elliptical", noise="correlated", noise_estimates=[_estimate(ds)])
    assert noise_crossings.is_full_rate(model)
    exact = fit_map(model, strict=False, likelihood="exact")
    fast = fit_map(model, strict=False)
    assert "exact O(N)" in exact["map_likelihood"]
    assert noise_crossings.NAME in fast["map_likelihood"]
    sd = np.sqrt(np.diag(exact["_cov"]))
    assert np.all(np.abs(fast["_vec"] - exact["_vec"]) < 0.2 * sd)
    assert np.all(np.abs(np.sqrt(np.diag(fast["_cov"])) / sd - 1) < 0.05)
    # chi2 is the exact whitened residuals' either way
    assert fast["chi2_dof"] == pytest.approx(exact["chi2_dof"], abs=1e-4)
    with pytest.raises(BeamInferError, match="likelihood"):
        fit_map(model, likelihood="dense")


@pytest.mark.slow
@pytest.mark.parametrize(("f_knee", "seed"), [(0.1, 41), (1.0, 42)])
def test_correlated_fit_holds_inputs_white_shows_bias(f_knee, seed):
    """44 circles, 86k samples: correlated within 3 sd, chi2 in band; white biased."""
    ds = continuous_transit(seed, f_knee_hz=f_knee)
    est = _estimate(ds)
    assert abs(est[1]["estimate"]["f_knee_hz"] / f_knee - 1) < 0.25
    model = build_model([ds], "elliptical", noise="correlated", noise_estimates=[est])
    fit = fit_map(model, strict=False)
    sd = np.sqrt(np.diag(fit["_cov"]))
    truth = truth_vector(model)
    assert np.all(np.abs(fit["_vec"] - truth) < 3 * sd)
    assert not fit["chi2_outside_band"]
    white = fit_map(build_model([ds], "elliptical", noise="white"), strict=False)
    assert white["chi2_outside_band"]
    assert np.all(np.sqrt(np.diag(white["_cov"])) < 0.99 * sd)  # white errors too small
    if f_knee == 1.0:
        pulls = (white["_vec"] - truth) / np.sqrt(np.diag(white["_cov"]))
        assert np.max(np.abs(pulls)) > 3


def test_fit_correlated_without_estimate_makes_one(tmp_path, capsys):
    """``fit --noise correlated`` on a TOD recording no 1/f: estimates it, says so."""
    import json

    from beaminfer.cli import main
    from beaminfer.formats.tod import write_tod
    from beaminfer.workflow.sample import correlated_estimates

    ds = continuous_transit(42, f_knee_hz=1.0, n_circles=20, step_arcmin=12.0, record_knee=False)
    tod = write_tod(ds, tmp_path / "imported.nc")
    assert main(["fit", str(tod), "--out", str(tmp_path), "--noise", "correlated"]) == 0
    err = capsys.readouterr().err
    assert "has no noise estimate" in err and "beaminfer noise" in err
    doc = json.loads(next(tmp_path.glob("fit_*.json")).read_text())
    assert doc["noise"]["model"] == "correlated"
    spec = doc["noise"]["transits"][0]
    assert abs(spec["f_knee_hz"] / 1.0 - 1) < 0.5 and spec["source"].startswith("estimated now")
    assert noise_crossings.NAME in doc["map_likelihood"]
    assert noise_crossings.NAME in doc["noise"]["likelihood"]
    # where no estimate can be made, the error says how to make one
    bad = ds.copy()
    del bad.attrs["sample_rate_hz"]
    path = write_tod(bad, tmp_path / "no_rate.nc")
    with pytest.raises(BeamInferError, match="beaminfer noise"):
        correlated_estimates([path], None, "correlated")
    assert correlated_estimates([path], None, "white") is None


def test_shape_buckets_bound_the_padding():
    """Rows and columns round up to a few shapes: fewer than 4 or 12.5 % padded."""
    sizes = np.arange(1, 2000)
    b = np.array([noise_crossings.shape_bucket(n) for n in sizes])
    assert np.all(b >= sizes) and np.all(np.diff(b) >= 0)
    assert np.all((b - sizes < 4) | (b <= 1.125 * sizes))
    assert len(set(b[(sizes >= 20) & (sizes <= 80)])) == 14


def test_noise_auto_without_estimate_says_white_and_how(tmp_path, capsys):
    """``--noise auto`` on an imported TOD (no estimate, no f_knee_hz): white, one line why."""
    from beaminfer.formats.tod import write_tod
    from beaminfer.workflow.sample import correlated_estimates

    ds = continuous_transit(3, n_circles=3, record_knee=False)
    tod = write_tod(ds, tmp_path / "imported.nc")
    for noise in ("auto", None):
        assert correlated_estimates([tod], None, noise) is None  # nothing estimated
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1
        assert "fitting white noise" in lines[0] and f"`beaminfer noise {tod}`" in lines[0]
    # a TOD that records its noise (here 1/f), or one with an estimate: no line
    known = write_tod(continuous_transit(3, n_circles=3), tmp_path / "known.nc")
    correlated_estimates([known], None, "auto")
    correlated_estimates([tod], [("noise_imported.json", {})], "auto")
    correlated_estimates([tod], None, "white")
    assert capsys.readouterr().err == ""


def test_log_likelihood_draws_go_in_batches():
    """The per-ring log-likelihood of many draws of a long series is made in batches."""
    from beaminfer.infer.sample import _in_batches

    draws = {"a": np.arange(10.0), "b": np.arange(20.0).reshape(10, 2)}

    def fn(d):
        return d["a"][:, None] + d["b"]

    whole = _in_batches(fn, draws, None)
    assert np.array_equal(_in_batches(fn, draws, 3), whole)
    assert np.array_equal(_in_batches(fn, draws, 30), whole) and whole.shape == (10, 2)
