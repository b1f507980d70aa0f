"""Batched NUTS (issue 20): fits of one structure run together give the one-at-a-time
posterior; other structures are refused; a batched validation ensemble has every
simulation exactly once."""

from __future__ import annotations

import json

import numpy as np
import pytest
from ensembles import tiny_validate_config as tiny_config

from beaminfer.errors import BeamInferError
from beaminfer.infer.batched import bucket_length, pad_likelihood, run_nuts_batched
from beaminfer.infer.fit import fit_map
from beaminfer.infer.models import BeamModel
from beaminfer.infer.products import enable_compile_cache
from beaminfer.infer.sample import posterior_draws, run_nuts
from beaminfer.workflow.validate.ensemble import blocks, run_ensemble
from beaminfer.workflow.validate.simulation import SimulationRunner

#: the sampler settings of every run here (one batched program, shared with the ensemble)
KW = dict(chains=2, draws=150, warmup=150)


@pytest.fixture(scope="module")
def three_fits():
    """Three SBC simulations of the tiny scenario: (models, MAP fits, seeds)."""
    runner = SimulationRunner(tiny_config(n_sims=3, **KW))
    models = []
    for i in range(3):
        _, td, _ = runner.simulate(i)
        models.append(BeamModel("circular", [td], priors=runner.scene.scenario.priors))
    return models, [fit_map(m) for m in models], [101, 102, 103]


def test_batched_posterior_is_the_one_at_a_time_posterior(three_fits):
    """Same seed: batched and one-at-a-time means agree within 0.1 posterior sd (and,
    with equal padded lengths, the draws agree to rounding: the same chains)."""
    models, fits, seeds = three_fits
    batched = run_nuts_batched(
        models,
        seeds=seeds,
        map_results=fits,
        batch_size=2,
        program_cache=enable_compile_cache(),
        **KW,
    )
    assert len(batched) == 3
    for m, f, s, (res, info) in zip(models, fits, seeds, batched, strict=True):
        one, one_info = run_nuts(m, seed=s, map_result=f, progress=False, **KW)
        assert res.z.shape == one.z.shape == (2, 150, m.n_params)
        assert res.stats["diverging"].shape == (2, 150)
        assert info["seed"] == s and info["batch_size"] == 2 and info["map"] is f
        a, b = posterior_draws(m, res), posterior_draws(m, one)
        for name in ("dx_arcmin", "dy_arcmin", "log_sigma", "log_r_k"):
            x, y = np.ravel(a[name]), np.ravel(b[name])
            assert abs(x.mean() - y.mean()) < 0.1 * y.std(), name
        if info["n_likelihood_samples"] == one_info["n_likelihood_samples"]:
            np.testing.assert_allclose(res.z, one.z, atol=1e-3)


def test_other_structures_are_refused_with_one_line(three_fits):
    models, fits, seeds = three_fits
    td = models[0].transits
    other = BeamModel("elliptical", td, priors=models[0].priors)
    with pytest.raises(BeamInferError, match="fit 1 differs from fit 0 in its model kind") as err:
        run_nuts_batched([models[0], other], seeds=[1, 2], **KW)
    assert "\n" not in str(err.value)
    with pytest.raises(BeamInferError, match="2 models but 1 seeds"):
        run_nuts_batched(models[:2], seeds=[1], **KW)


def test_padding_adds_only_a_constant(three_fits):
    """Padded samples change the log-density by a constant: same gradient, same MAP."""
    import jax
    from numpyro.infer.util import potential_energy

    models, fits, _ = three_fits
    w = models[0].whiten(fits[0]["_vec"], fits[0]["_cov"])
    n = int(w.likelihood_arrays[0]["obs"].shape[0])
    p = pad_likelihood(w, [n + 700])
    assert p.likelihood_arrays[0]["obs"].shape == (n + 700,)
    assert p.likelihood_arrays[0]["jac"].shape[-1] == n + 700

    def u(model, z):
        args = (model.likelihood_arrays, model.whitening)
        return potential_energy(model, args, {}, {"z": z})

    u_p, u_w = (jax.jit(lambda z, m=m: u(m, z)) for m in (p, w))

    def shift(z):
        return float(u_p(z) - u_w(z))

    za, zb = np.zeros(w.n_params), 0.3 * np.ones(w.n_params)
    assert shift(za) == pytest.approx(shift(zb), abs=1e-9)
    grad_p, grad_w = (jax.jit(jax.grad(lambda z, m=m: u(m, z))) for m in (p, w))
    np.testing.assert_allclose(grad_p(zb), grad_w(zb))
    assert [bucket_length(k) for k in (1, 512, 513, 2048, 2049, 4097, 9000)] == [
        512, 512, 1024, 2048, 2560, 5120, 10240,
    ]  # fmt: skip


def test_batched_ensemble_has_every_simulation_once_and_resumes(tmp_path):
    """Blocks of 2: every simulation exactly once; a deleted result is recomputed in its
    block, the same to the bit, and the block's other result is left as it was."""
    # the bookkeeping does not depend on the chains' length: 50 + 50 steps, not KW's 150 + 150
    from distributed import LocalCluster

    cfg = tiny_config(n_sims=3, chains=2, draws=50, warmup=50)
    assert blocks(3, 2, [2]) == [[2]] and blocks(5, 2, [0, 3]) == [[0, 1], [2, 3]]
    # both runs on one worker thread in this process (run_ensemble's own LocalCluster is
    # tested in tests/workflow/test_validate.py): no worker process imports JAX twice
    with LocalCluster(
        n_workers=1,
        processes=False,
        threads_per_worker=1,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as cluster:
        addr = cluster.scheduler_address
        res = run_ensemble(cfg, tmp_path, scheduler=addr, progress=False, batch=2, nuts_batch=2)
        assert [r["index"] for r in res] == [0, 1, 2]
        assert all(r["status"] == "ok" and r["batch"] == 2 for r in res), res
        files = sorted((tmp_path / "sims").glob("sim_*.json"))
        assert [p.name for p in files] == [f"sim_{i:05d}.json" for i in range(3)]
        assert [json.loads(p.read_text())["index"] for p in files] == [0, 1, 2]
        timeline = json.loads((tmp_path / "timeline.json").read_text())  # per-block timings
        assert [(b["first"], b["size"]) for b in timeline["blocks"]] == [(0, 2), (2, 1)]
        assert timeline["config_digest"] == cfg.digest() and "beaminfer_version" in timeline
        assert all(0 <= b["start_s"] <= b["end_s"] <= b["arrived_s"] for b in timeline["blocks"])
        kept = files[0].stat().st_mtime_ns
        files[1].unlink()
        again = run_ensemble(cfg, tmp_path, scheduler=addr, progress=False, batch=2, nuts_batch=2)
        assert again[1]["params"] == res[1]["params"]
        assert files[0].stat().st_mtime_ns == kept
        with pytest.raises(BeamInferError, match="--batch must be >= 1"):
            run_ensemble(cfg, tmp_path, progress=False, batch=0)


def test_batched_map_is_fit_map(three_fits):
    """The vectorized Levenberg-Marquardt fit reaches fit_map's (MINPACK's) minimum: the
    same MAP, covariance, chi2, DOF and reported errors; a failed check is returned."""
    from beaminfer.infer.batched_fit import fit_map_batched

    models, fits, _ = three_fits
    batched = fit_map_batched(models, batch_size=2, errors="return")
    for a, b in zip(fits, batched, strict=True):
        sd = np.sqrt(np.diag(a["_cov"]))
        assert np.all(np.abs(a["_vec"] - b["_vec"]) < 1e-5 * sd)
        np.testing.assert_allclose(b["_cov"], a["_cov"], rtol=1e-5)
        for key in ("chi2", "dof", "chi2_dof", "p_eff"):
            assert b[key] == pytest.approx(a[key], rel=1e-8), key
        assert b["n_data"] == a["n_data"] and b["constrained"] == a["constrained"]
        for name, pe in a["params"].items():
            assert b["params"][name]["error"] == pytest.approx(pe["error"], rel=1e-5), name
    # a patch too small for the beam: fit_map refuses it, the batched fit returns the refusal
    from beaminfer.infer.checks import PatchTooSmallError

    narrow = [dataclasses_replace_attrs(m, patch_half_width_deg=0.2) for m in models[:2]]
    out = fit_map_batched(narrow, errors="return")
    assert all(isinstance(r, PatchTooSmallError) for r in out), out
    with pytest.raises(PatchTooSmallError):
        fit_map_batched(narrow)


def dataclasses_replace_attrs(model, **attrs):
    """The model on transits whose TOD attributes are updated by ``attrs``."""
    import dataclasses

    transits = [dataclasses.replace(t, attrs={**t.attrs, **attrs}) for t in model.transits]
    return BeamModel(model.kind, transits, priors=model.priors)


@pytest.fixture(scope="module")
def correlated_fits(three_fits):
    """Two of the fits with the correlated (per-ring block) likelihood, and their MAPs."""
    models, _, seeds = three_fits
    corr = [
        BeamModel("circular", m.transits, priors=m.priors, noise="correlated") for m in models[:2]
    ]
    assert all(m.noise == "correlated" and "w_inv" in m.arrays[0] for m in corr)
    return corr, [fit_map(m) for m in corr], seeds[:2]


def test_padded_ring_blocks_add_exactly_nothing(correlated_fits):
    """Ring blocks padded to a bucket of rings and samples per ring (and the sample axis
    to its bucket): the same log-density and gradient, to rounding (issue 32)."""
    import jax
    from numpyro.infer.util import potential_energy

    from beaminfer.infer.batched import block_shapes, pad_to_buckets

    corr, fits, _ = correlated_fits
    w = corr[0].whiten(fits[0]["_vec"], fits[0]["_cov"])
    p = pad_to_buckets(w)
    (r, m), (r_p, m_p) = block_shapes(w)[0], block_shapes(p)[0]
    assert (r_p, m_p) != (r, m) and r_p >= r and m_p >= m  # something was padded
    assert p.likelihood_arrays[0]["w_inv"].shape == (r_p, m_p, m_p)

    def u(model, z):
        return potential_energy(model, (model.likelihood_arrays, model.whitening), {}, {"z": z})

    for z in (np.zeros(w.n_params), 0.3 * np.ones(w.n_params), -np.arange(w.n_params) / 4):
        assert float(u(p, z)) == pytest.approx(float(u(w, z)), rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(
            jax.grad(lambda z: u(p, z))(z), jax.grad(lambda z: u(w, z))(z), rtol=1e-10, atol=1e-9
        )


def test_bucketed_correlated_map_is_the_unpadded_map(correlated_fits):
    """The batched MAP of a correlated model padded to its bucket is the unpadded one's to
    1e-8 (same Levenberg-Marquardt steps: the pads whiten to 0), and fit_map's (MINPACK)
    to its tolerance; chi2 and the covariance too (issue 32)."""
    import jax
    import jax.numpy as jnp

    from beaminfer.infer.batched import pad_to_buckets
    from beaminfer.infer.batched_fit import _solver, fit_map_batched

    corr, fits, _ = correlated_fits
    model = corr[0]
    padded = pad_to_buckets(model)
    assert padded.likelihood_arrays[0]["obs"].shape[0] > model.arrays[0]["obs"].shape[0]
    mean, sd = (jnp.asarray(v) for v in model.prior_vectors())
    x0 = jnp.asarray(model.initial_vector())

    def solve(m):
        arrays = [{k: jnp.asarray(v) for k, v in a.items()} for a in m.likelihood_arrays]
        return jax.device_get(jax.jit(_solver(m))(arrays, mean, sd, x0))

    exact, bucketed = solve(model), solve(padded)
    assert bool(exact["converged"]) and bool(bucketed["converged"])
    err = np.sqrt(np.diag(exact["cov"]))
    assert np.max(np.abs(bucketed["vec"] - exact["vec"]) / err) < 1e-8
    assert float(bucketed["chi2"]) == pytest.approx(float(exact["chi2"]), rel=1e-10)
    np.testing.assert_allclose(bucketed["cov"], exact["cov"], rtol=1e-8)
    assert float(bucketed["p_eff"]) == pytest.approx(float(exact["p_eff"]), rel=1e-8)
    # the campaign's batched fit (one program per bucket) against fit_map (MINPACK)
    for f, b in zip(fits, fit_map_batched(corr, batch_size=1), strict=True):
        e = np.sqrt(np.diag(f["_cov"]))
        assert np.all(np.abs(b["_vec"] - f["_vec"]) < 1e-5 * e)
        for key in ("chi2", "dof", "chi2_dof", "p_eff"):
            assert b[key] == pytest.approx(f[key], rel=1e-8), key


def test_correlated_models_share_bucketed_programs(correlated_fits):
    """Correlated ring-block likelihoods are padded to their bucket: two fits of one
    bucket run one compiled program, the posterior of run_nuts (unpadded) within Monte
    Carlo error (the padding changes only the order of the sums)."""
    from beaminfer.infer.programs import ProgramCache

    corr, fits, seeds = correlated_fits
    cache = ProgramCache()
    batched = run_nuts_batched(
        corr, seeds=seeds, map_results=fits, batch_size=1, program_cache=cache, **KW
    )
    assert len(cache.programs) == 1  # one program for both fits
    for m, f, s, (res, info) in zip(corr, fits, seeds, batched, strict=True):
        one, one_info = run_nuts(m, seed=s, map_result=f, progress=False, **KW)
        assert info["batch_size"] == 1
        assert info["n_likelihood_samples"] >= one_info["n_likelihood_samples"]
        a, b = posterior_draws(m, res), posterior_draws(m, one)
        for name in ("dx_arcmin", "dy_arcmin", "log_sigma", "log_r_k"):
            x, y = np.ravel(a[name]), np.ravel(b[name])
            assert abs(x.mean() - y.mean()) < 0.25 * y.std(), name
            assert 0.7 < x.std() / y.std() < 1.4, name
