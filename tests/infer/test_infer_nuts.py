"""NUTS posteriors against inputs, Fisher bounds and the MAP fit (issue 3)."""

from __future__ import annotations

import contextlib
import io
import json

import arviz as az
import numpy as np
import pytest

from beaminfer.formats.diagnostics import converged
from beaminfer.formats.tod import load_transits
from beaminfer.infer.fisher import fisher_bounds
from beaminfer.infer.fit import fit_map, truth_from_attrs
from beaminfer.infer.models import BeamModel
from beaminfer.infer.sample import run_nuts, summarize, to_inference_data

NAMES = ("sigma_arcmin", "r", "x_star", "y_star", "r_k_mk")


@pytest.fixture(scope="module")
def jupiter_cli_run(tods, tmp_path_factory):
    """``beaminfer sample`` of Jupiter I, in this process (``beaminfer.cli.main``; the
    command's own process is tested in tests/cli), 4 chains x (400 + 600) as the other
    paper cases here: ESS >= 400 is still required, and the 15 % sd checks are 4 times
    the Monte Carlo error of an sd at that ESS (issue 27: 4 x (500 + 1000) before)."""
    from beaminfer.cli import main

    out = tmp_path_factory.mktemp("nuts")
    tod = tods[("elliptical", "jupiter", 1)]
    argv = ["sample", str(tod), "--model", "elliptical", "--chains", "4", "--draws", "600"]
    argv += ["--warmup", "400", "--seed", "3", "--out", str(out), "--quiet"]
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(argv)
    assert code == 0, err.getvalue()
    return out


def _values(idata, name):
    return np.asarray(idata.posterior[name]).reshape(-1, *idata.posterior[name].shape[2:])


def _check_posterior(idata, fit, fisher_reported, truth, names=NAMES, tol=0.15):
    for name in names:
        if name not in truth:
            continue
        x = _values(idata, name)
        mean, sd = x.mean(0), x.std(0)
        tv = np.atleast_1d(truth[name]) if x.ndim > 1 else truth[name]
        assert np.all(np.abs(mean - tv) < 3 * sd), name
        cr = np.asarray(fisher_reported[name]["error"])
        np.testing.assert_allclose(sd, cr.reshape(np.shape(sd)), rtol=tol, err_msg=name)
        mp = np.asarray(fit["params"][name]["value"]).reshape(np.shape(mean))
        me = np.asarray(fit["params"][name]["error"]).reshape(np.shape(mean))
        assert np.all(np.abs(mp - mean) < 0.5 * sd), name
        np.testing.assert_allclose(me, sd, rtol=tol, err_msg=name)


def test_cli_posterior_file_and_convergence(jupiter_cli_run, tods):
    out = jupiter_cli_run
    idata = az.from_netcdf(out / "posterior_elliptical.nc")
    for g in ("posterior", "sample_stats", "observed_data", "log_likelihood"):
        assert g in idata.groups(), g
    assert idata.posterior.attrs["beaminfer_version"]
    assert idata.posterior.attrs["seed"] == 3
    summary = json.loads((out / "summary_elliptical.json").read_text())
    assert converged(summary["diagnostics"])  # R-hat, ESS bulk and tail, no divergence
    fit = json.loads((out / "fit_elliptical.json").read_text())
    fisher = json.loads((out / "fisher_elliptical.json").read_text())
    m = BeamModel("elliptical", load_transits([tods[("elliptical", "jupiter", 1)]]))
    _check_posterior(idata, fit, fisher["reported"], truth_from_attrs(m))
    # eps: input 0 deg, within 3 sd
    eps = _values(idata, "eps_deg")
    assert abs(eps.mean()) < 3 * eps.std()


# slow (issue 27, ~3 s each): the paper's other cases through NUTS, 4 x (400 + 600); the
# Jupiter I elliptical case above keeps the claim in the fast tier
@pytest.mark.slow
@pytest.mark.parametrize(
    "case,planet,kind",
    [("circular", "jupiter", "circular"), ("elliptical", "saturn", "elliptical")],
)
def test_nuts_other_paper_cases(tods, case, planet, kind):
    m = BeamModel(kind, load_transits([tods[(case, planet, 1)]]))
    fit = fit_map(m)
    mcmc, info = run_nuts(
        m, chains=4, draws=600, warmup=400, seed=1, progress=False, map_result=fit
    )
    idata = to_inference_data(m, mcmc, info)
    _, diag = summarize(idata)
    assert converged(diag), diag
    fb = fisher_bounds(m, fit["_vec"])
    _check_posterior(idata, fit, fb["reported"], truth_from_attrs(m))


def test_elliptical_model_on_circular_input(tods):
    m = BeamModel("elliptical", load_transits([tods[("circular", "jupiter", 1)]]))
    mcmc, info = run_nuts(m, chains=4, draws=600, warmup=400, seed=2, progress=False)
    idata = to_inference_data(m, mcmc, info)
    _, diag = summarize(idata)
    assert diag["divergences"] == 0
    g = np.stack([_values(idata, "g1"), _values(idata, "g2")], -1)
    mean, cov = g.mean(0), np.cov(g.T)
    assert float(mean @ np.linalg.solve(cov, mean)) < 11.8  # r = 1 inside the 99.7 % region


# > 30 s (4 x 1000 steps of a 222-parameter model): the pointing model's recovery is
# checked fast by its MAP fit (tests/infer/test_infer_map.py) and its parts
# (tests/infer/test_model_parts.py); NUTS itself by the other tests here
@pytest.mark.slow
def test_nuts_pointing_model_recovers_r(tods):
    """1' pointing error: the hierarchical pointing model's posterior covers the input r."""
    m = BeamModel("elliptical", load_transits([tods[("pointing", "jupiter", 1)]]), pointing=True)
    res, info = run_nuts(m, chains=4, draws=500, warmup=500, seed=5, progress=False)
    idata = to_inference_data(m, res, info)
    _, diag = summarize(idata)
    # 222 parameters mix more slowly than the 6 of the white-noise case: R-hat 1.003-1.009
    # over seeds with 4 x 500 draws, so the bar here is 1.02
    assert diag["max_r_hat"] <= 1.02
    assert diag["divergences"] <= 0.01 * 4 * 500
    assert idata.posterior["offset_0"].shape[2:] == (m.transits[0].n_rings, 2)
    r = _values(idata, "r")
    assert abs(r.mean() - 1.3) < 2 * r.std()


def test_one_chain_without_r_hat_is_not_converged():
    """One chain has no split R-hat (None or NaN in the summary): never "converged", no crash."""
    from beaminfer.formats.diagnostics import converged

    ok = {"max_r_hat": 1.001, "min_ess_bulk": 900.0, "min_ess_tail": 800.0, "divergences": 0}
    assert converged(ok)
    assert not converged({**ok, "max_r_hat": None})
    assert not converged({**ok, "max_r_hat": float("nan")})
    assert not converged({**ok, "min_ess_tail": None})
    assert not converged({**ok, "divergences": 1})
