"""The correlated-noise likelihood (issue 15): quasiseparable vs dense, gradients, recovery.

The ring-mode Jupiter I transit is simulated once with f_knee = 1 Hz. Its f_knee = 0.05 Hz
twin is built from it exactly: the white draw comes first from the noise generator
(reproduced here), and the 1/f part of the same generator's draws scales as
f_knee^(slope/2) (the OU variances are proportional to f_knee^slope, the normal deviates
do not depend on them), so white + sqrt(0.05) (noise - white) is what the simulator
writes at 0.05 Hz (checked to 6e-16 when this test was written; docs/noise.md).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import MODELS, simulate_one

from beaminfer.errors import BeamInferError
from beaminfer.infer import noise_cov as nc
from beaminfer.infer import quasisep as qs

SEED = 20001102


@pytest.fixture(scope="module")
def ring_tods(tmp_path_factory):
    """Jupiter I, elliptical, ring mode: TransitData at f_knee 1.0 and 0.05 Hz (slope 1)."""
    import dataclasses

    import xarray as xr

    from beaminfer.formats.tod import load_transit
    from beaminfer.simulate.run import PLANET_ORDER

    out = tmp_path_factory.mktemp("ring_1f")
    path = simulate_one(
        MODELS / "paper_jupiter1_elliptical.toml",
        out,
        noise={"white_sigma_mk": 0.17, "f_knee_hz": 1.0, "slope": 1.0},
    )[0]
    ds = xr.load_dataset(path)
    white = np.random.default_rng([SEED, PLANET_ORDER["jupiter"], 1, 1]).normal(
        0.0, 0.17, ds.sizes["sample"]
    )
    twin = ds.copy()
    twin["noise_mk"] = ("sample", white + math.sqrt(0.05) * (ds.noise_mk.values - white))
    twin["total_mk"] = twin["signal_mk"] + twin["noise_mk"]
    twin.attrs["f_knee_hz"] = 0.05
    one = load_transit(ds)
    return {1.0: dataclasses.replace(one, path=str(path)), 0.05: load_transit(twin)}


_MODELS: dict = {}


def _model(td, noise, kind="elliptical"):
    """The model of a transit, built once per (transit, noise) in this module."""
    from beaminfer.infer.models import BeamModel

    key = (id(td), noise, kind)
    if key not in _MODELS:
        _MODELS[key] = BeamModel(kind, [td], noise=noise)
    return _MODELS[key]


def _laplace(model, vec):
    """Laplace covariance from the exact Hessian of -ln p (not the Gauss-Newton one)."""
    from numpyro.infer.util import log_density

    def neg(v):
        return -log_density(model, (model.arrays, None), {}, model.unpack(v))[0]

    return np.linalg.inv(np.asarray(jax.hessian(neg)(jnp.asarray(vec))))


# -- the O(N) likelihood ---------------------------------------------------------------


def _series(n=300, seed=3):
    rng = np.random.default_rng(seed)
    # arcs of 40 samples 1/36 s apart, 60 s between arcs, as every-circle data
    t = (np.arange(n) % 40) / 36.0 + 60.0 * (np.arange(n) // 40) + rng.uniform(0, 1e-3, n)
    spec = nc.NoiseSpec(0.17, 0.1, 1.0, 36.0, 1.0 / 600.0, 1, 60.0, "circle")
    return np.sort(t), spec, rng


def test_quasisep_equals_dense_cholesky():
    t, spec, rng = _series()
    y = rng.normal(0.0, 0.5, t.size)
    dense = np.asarray(
        nc.ring_covariance(
            t, 0.17, 0.1, 1.0, lam=spec.rates, sample_rate_hz=36.0, n_circles=1, period_s=60.0
        )
    )
    chol = nc.cholesky(jnp.asarray(dense))
    ref = float(nc.gaussian_loglike(jnp.asarray(y), chol))
    white, amps, rates = qs.fold_fast(t, spec.sigma_mk**2, spec.variances, spec.rates)
    assert amps.size < spec.rates.size  # the fastest components were folded ...
    folded = qs.dense_covariance(t, white, amps, rates)
    np.testing.assert_allclose(folded, dense, rtol=1e-14, atol=1e-16)  # ... changing nothing
    fac = qs.factor(t, white, amps, rates)
    key, d = qs.register(fac), jnp.asarray(fac.d)
    assert abs(float(qs.loglike(key, d, y)) - ref) < 1e-8
    # chi2 of the whitened residuals, and L (L^-1 y) = y
    zw = np.asarray(qs.whiten(key, d, y))
    assert np.sum(zw**2) == pytest.approx(float(y @ np.linalg.solve(dense, y)), rel=1e-10)
    back = qs.apply_lower(key, qs.solve_lower(key, y))
    np.testing.assert_allclose(np.asarray(back), y, atol=1e-12)
    # and its gradient in the residuals: -K^-1 y (reverse mode: the transposed solve)
    g = jax.jit(jax.grad(lambda v: qs.loglike(key, d, v)))(jnp.asarray(y))
    np.testing.assert_allclose(np.asarray(g), -np.linalg.solve(dense, y), rtol=1e-7, atol=1e-9)


def test_quasisep_products_against_the_dense_factor():
    """L^-1, L^-T, L, L^T against the dense Cholesky factor; jacfwd, hessian and vmap."""
    t, spec, rng = _series(n=120, seed=4)
    white, amps, rates = qs.fold_fast(t, spec.sigma_mk**2, spec.variances, spec.rates)
    dense = qs.dense_covariance(t, white, amps, rates)
    fac = qs.factor(t, white, amps, rates)
    key, d = qs.register(fac), jnp.asarray(fac.d)
    chol = np.linalg.cholesky(dense)
    np.testing.assert_allclose(fac.d, np.diag(chol) ** 2, rtol=1e-12)
    unit = chol / np.diag(chol)  # K = L D L^T, L unit lower triangular
    inv = np.linalg.inv(unit)
    y = rng.normal(0.0, 1.0, (t.size, 3))
    for op, mat in [
        ("solve_lower", inv),
        ("solve_upper", inv.T),
        ("matmul_lower", unit),
        ("matmul_upper", unit.T),
    ]:
        np.testing.assert_allclose(np.asarray(qs.linear(key, y, op)), mat @ y, atol=1e-11)
    # forward mode (the MAP's Jacobian) and the Hessian of the log-likelihood
    jac = jax.jit(jax.jacfwd(lambda v: qs.whiten(key, d, v)))(jnp.asarray(y[:, 0]))
    np.testing.assert_allclose(np.asarray(jac), inv / np.sqrt(fac.d)[:, None], atol=1e-11)
    hess = jax.hessian(lambda v: qs.loglike(key, d, v))(jnp.asarray(y[:, 0]))
    np.testing.assert_allclose(np.asarray(hess), -np.linalg.inv(dense), rtol=1e-8, atol=1e-9)
    # a batch of residuals (the PPC, vectorised chains): one call, the batch as columns
    batch = jax.jit(jax.vmap(jax.grad(lambda v: qs.loglike(key, d, v))))(jnp.asarray(y.T))
    np.testing.assert_allclose(np.asarray(batch), -np.linalg.solve(dense, y).T, atol=1e-9)


def test_quasisep_factor_lives_as_long_as_its_key():
    """A factor is released with its key; a key without a factor is refused in one line."""
    import gc

    t, spec, _ = _series(n=40)
    white, amps, rates = qs.fold_fast(t, spec.sigma_mk**2, spec.variances, spec.rates)
    token = qs.register(qs.factor(t, white, amps, rates))
    k = int(token)
    assert qs.lookup(k).n_components == amps.size
    with pytest.raises(BeamInferError, match="5 samples with a factor of 40"):
        qs.lookup(k).apply(np.zeros(5), "solve_lower")
    del token
    gc.collect()
    with pytest.raises(BeamInferError, match="no celerite factor"):
        qs.lookup(k)
    with pytest.raises(BeamInferError, match="time order"):
        qs.factor(t[::-1], white, amps, rates)


def test_series_draws_have_the_series_covariance():
    """The PPC's every-circle noise draws L (sqrt(D) xi) have the covariance K, data order."""
    t, spec, rng = _series(n=80, seed=6)
    shuffled = rng.permutation(t.size)  # the data need not be in time order
    factors = nc.series_factor(spec, t[shuffled])
    draws = nc.series_draws(factors, np.random.default_rng(2), 4000)
    white, amps, rates, _ = nc.series_kernel(spec, t)
    cov = qs.dense_covariance(t[shuffled], white, amps, rates)
    emp = np.cov(draws.T)
    se = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / 4000)
    assert np.max(np.abs(emp - cov) / se) < 5.0


@pytest.mark.parametrize("slope", [0.5, 1.0, 1.5, 1.9])
def test_coarse_ou_grid_matches_the_simulators_kernel(slope):
    """The likelihood's 2-per-decade grid: PSD within 1 % of the simulator's 6 per decade
    over 1/span .. Nyquist, and its covariance at every lag from 0 to the span within 1 %."""
    from beaminfer.instrument.noise_psd import LIKELIHOOD_PER_DECADE, PER_DECADE, ou_rates

    fs, span = 72.0, 9.5 * 86400.0  # every-circle Jupiter I: 5' steps, 9.5 days
    spec = nc.NoiseSpec(0.17, 0.1, slope, fs, 1.0 / span, 1, 60.0, "circle")
    t = np.concatenate([[0.0], np.geomspace(1.0 / fs, span, 300)])  # lags from t_0
    white, amps, rates, err = nc.series_kernel(spec, t)
    assert LIKELIHOOD_PER_DECADE < PER_DECADE and err < 0.01
    assert rates.size < ou_rates(fs, 1.0 / span).size / 2
    fine_white, fine_amps, fine_rates, fine_err = nc.series_kernel(spec, t, PER_DECADE)
    assert fine_err == 0.0
    lags = t - t[0]
    fine = np.exp(-np.outer(lags, fine_rates)) @ fine_amps + fine_white * (lags == 0)
    coarse = np.exp(-np.outer(lags, rates)) @ amps + white * (lags == 0)
    assert np.max(np.abs(coarse / fine - 1.0)) < 0.01


def test_ring_blocks_offset_and_conditioning():
    """The precomputed blocks: the offset equals Sherman-Morrison, pruning conditions."""
    rng = np.random.default_rng(5)
    spec = nc.NoiseSpec(0.17, 1.0, 1.0, 72.0, 1e-6, 120, 60.0, "ring")
    t = np.arange(30) / 72.0
    ring = np.zeros(30, np.int32)
    r = rng.normal(0.0, 0.4, 30)
    cov = nc.ring_block_covariance(spec, t)
    chol = nc.cholesky(jnp.asarray(cov))
    blocks = nc.ring_whiteners(spec, t, ring, 1, offset_sd_mk=0.5)
    got = float(nc.block_loglike(blocks, jnp.asarray(r))[0])
    assert got == pytest.approx(
        float(nc.offset_marginal_loglike(jnp.asarray(r), chol, 0.25)), abs=1e-9
    )
    # keep 12 samples, condition on the other 18: full = p(r_P) + p(r_K | r_P)
    keep = np.arange(9, 21)
    pruned = np.setdiff1d(np.arange(30), keep)
    blocks = nc.ring_whiteners(spec, t, ring, 1, keep=keep, fixed_resid=r)
    cond = float(nc.block_loglike(blocks, jnp.asarray(r[keep]))[0])
    c_pp = nc.cholesky(jnp.asarray(cov[np.ix_(pruned, pruned)]))
    marg = float(nc.gaussian_loglike(jnp.asarray(r[pruned]), c_pp))
    assert cond + marg == pytest.approx(float(nc.gaussian_loglike(jnp.asarray(r), chol)), abs=1e-9)


def test_gradient_of_correlated_log_density(ring_tods):
    from numpyro.infer.util import log_density

    model = _model(ring_tods[1.0], "correlated")
    vec = np.asarray(model.initial_vector()) + 0.01

    def lp(v):
        return log_density(model, (model.arrays, None), {}, model.unpack(v))[0]

    grad = np.asarray(jax.jit(jax.grad(lp))(jnp.asarray(vec)))
    f = jax.jit(lp)
    for k in range(vec.size):
        h = 1e-5 * max(1.0, abs(vec[k]))
        e = np.zeros(vec.size)
        e[k] = h
        fd = (float(f(jnp.asarray(vec + e))) - float(f(jnp.asarray(vec - e)))) / (2 * h)
        assert fd == pytest.approx(grad[k], rel=1e-5, abs=1e-4)


# -- Jupiter I, ring mode ------------------------------------------------------------


@pytest.mark.parametrize("f_knee", [0.05, 1.0])
@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_ring_correlated_recovers_inputs(ring_tods, f_knee):
    from beaminfer.infer.fisher import fisher_bounds
    from beaminfer.infer.fit import fit_map, truth_vector

    model = _model(ring_tods[f_knee], None)  # auto: f_knee > 0 -> correlated
    assert model.noise == "correlated"
    fit = fit_map(model, strict=False)
    assert fit["noise"]["model"] == "correlated"
    assert abs(fit["chi2_dof"] - 1.0) < 0.03
    truth = truth_vector(model)
    cov = _laplace(model, fit["_vec"])
    sd = np.sqrt(np.diag(cov))
    pulls = (fit["_vec"] - truth) / sd
    assert np.all(np.abs(pulls) < 2.5), pulls
    # the Laplace sd (exact Hessian at the MAP, prior included) against the Fisher bound of
    # the correlated likelihood at the true parameters
    bound = np.sqrt(np.diag(fisher_bounds(model, truth)["_cov"]))
    assert np.all(np.abs(sd / bound - 1.0) < 0.15), sd / bound


def test_ring_white_model_shows_the_bias(ring_tods):
    """The diagnosis: at f_knee 1 Hz the white model is biased and its chi2/DOF far off."""
    from beaminfer.infer.fit import fit_map, truth_vector

    model = _model(ring_tods[1.0], "white")
    fit = fit_map(model, strict=False)
    pulls = (fit["_vec"] - truth_vector(model)) / np.sqrt(np.diag(fit["_cov"]))
    assert fit["chi2_dof"] > 1.5
    assert np.max(np.abs(pulls)) > 5.0


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_ppc_draws_have_the_ring_covariance(ring_tods):
    from beaminfer.infer.ppc import noise_draws

    model = _model(ring_tods[1.0], "correlated")
    arr = model.arrays[0]
    draws = noise_draws(model, 0, np.random.default_rng(1), 4000)
    idx = np.asarray(arr["w_index"][3, : int(arr["w_count"][3])])
    t = model.transits[0].time_s[idx]
    cov = nc.ring_block_covariance(model.noise_specs[0], t)
    emp = np.cov(draws[:, idx].T)
    # Monte Carlo error of a covariance entry ~ sqrt((C_ii C_jj + C_ij^2) / n)
    se = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / 4000)
    assert np.max(np.abs(emp - cov) / se) < 5.0


# -- Jupiter I, every circle -----------------------------------------------------------


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_every_circle_correlated_map(tmp_path):
    """A shortened every-circle transit (1.5 deg patch, 10' steps): MAP within 3 sd."""
    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.fit import fit_map, truth_vector

    path = simulate_one(
        MODELS / "paper_jupiter1_elliptical.toml",
        tmp_path,
        scanning={"sampling": "circle", "patch_half_width_deg": 1.5, "sample_step_arcmin": 10.0},
        noise={"white_sigma_mk": 0.17, "f_knee_hz": 0.1, "slope": 1.0},
    )[0]
    model = _model(load_transit(path), None)
    assert model.noise == "correlated" and "q_key" in model.arrays[0]
    fit = fit_map(model, strict=False)
    sd = np.sqrt(np.diag(fit["_cov"]))
    pulls = (fit["_vec"] - truth_vector(model)) / sd
    assert np.all(np.abs(pulls) < 3.0), pulls
    assert abs(fit["chi2_dof"] - 1.0) < 5 * math.sqrt(2.0 / fit["dof"])
    # the likelihood's coarse OU grid against the simulator's own: the same posterior
    from beaminfer.infer.models import BeamModel
    from beaminfer.instrument.noise_psd import PER_DECADE

    t = model.transits[0]
    fine = nc.series_factor(model.noise_specs[0], t.time_s, per_decade=PER_DECADE)
    assert nc.series_components(fine) > 2 * nc.series_components(model.arrays[0])
    ref = fit_map(BeamModel("elliptical", [t], noise="correlated", noise_factors=(fine,)))
    assert np.max(np.abs(fit["_vec"] - ref["_vec"]) / sd) < 0.01
    np.testing.assert_allclose(np.sqrt(np.diag(ref["_cov"])), sd, rtol=1e-3)
    assert abs(fit["chi2"] - ref["chi2"]) < 0.05 * math.sqrt(2.0 * fit["dof"])


def test_fit_command_records_the_noise_model(ring_tods, tmp_path):
    import json

    from beaminfer.cli import main

    tod = ring_tods[1.0].path
    assert main(["fit", tod, "--out", str(tmp_path), "--noise", "correlated"]) == 0
    doc = json.loads((tmp_path / "fit_elliptical.json").read_text())
    assert doc["noise"]["model"] == "correlated"
    assert doc["noise"]["transits"][0]["f_knee_hz"] == 1.0
    assert "correlated" in doc["table"] and abs(doc["chi2_dof"] - 1.0) < 0.03
    # an estimate file that is not one, or one made of another TOD: a one-line refusal
    bad = tmp_path / "noise_x.json"
    bad.write_text(json.dumps({"format": "other"}))
    assert main(["fit", tod, "--out", str(tmp_path), "--force", "--noise-estimate", str(bad)]) == 2


def test_full_rate_likelihood_is_named_as_the_sampler_ran_it():
    """A full-rate transit whose crossings were cut into blocks is named for the crossings;
    one that kept the exact series (crossings too close, e.g. in-patch arcs only) is named
    for the series, never for the crossings; a joint fit of both says which."""
    from beaminfer.infer.likelihood import NoiseLikelihood
    from beaminfer.infer.noise_crossings import NAME

    spec = nc.NoiseSpec(0.5, 0.1, 1.0, 32.5, 1e-3, 1, 60.0, "circle", "imported")
    lik = NoiseLikelihood("correlated", (spec, spec), 0.0)
    blocks, series = {"w_inv": np.eye(2)}, {"q_d": np.ones(2)}
    both = lik.name([blocks, blocks])
    assert NAME in both and "series" not in both.split(",")[0]
    alone = lik.name([series, series])
    assert NAME not in alone and "exact O(N) series" in alone and "too close" in alone
    mixed = lik.name([blocks, series])
    assert "1 of 2 transits" in mixed and "exact O(N) series" in mixed
    assert "exact O(N) series" in lik.line([series, series])
    assert lik.record([series, series])["likelihood"] == alone
    # not yet whitened: the plan, both ways
    plan = lik.name()
    assert NAME in plan and "exact O(N) series" in plan
    ring = nc.NoiseSpec(0.5, 0.1, 1.0, 32.5, 1e-3, 50, 60.0, "ring", "tod")
    assert (
        NoiseLikelihood("correlated", (ring,), 0.0)
        .name([blocks])
        .endswith("per-ring Gaussian blocks")
    )
