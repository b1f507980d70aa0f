"""The public API (issue 18): lazy import, in-memory simulation, fit, sample, budget, and
the plain NumPyro model sampling the same posterior as ``beaminfer.sample``."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from helpers import MODELS

import beaminfer

JUPITER_I = MODELS / "paper_jupiter1_elliptical.toml"
REPORTED = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star", "r_k_mk")


def test_import_is_lazy_and_changes_no_global_state():
    code = (
        "import sys, beaminfer\n"
        "assert 'jax' not in sys.modules and 'beaminfer.api' not in sys.modules, 'eager'\n"
        "assert 'matplotlib' not in sys.modules\n"
        "assert set(beaminfer.API) <= set(dir(beaminfer))\n"
        "f = beaminfer.fit\n"
        "assert 'beaminfer.api' in sys.modules\n"
        "import jax\n"
        "assert not jax.config.jax_enable_x64, 'float64 switched on by an import'\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        beaminfer.nope  # noqa: B018


def test_every_public_name_is_documented_with_units():
    from beaminfer import api

    for name in beaminfer.API:
        doc = getattr(api, name).__doc__
        assert doc and "Parameters" in doc and "Returns" in doc, name
    assert "arcmin" in api.numpyro_model.__doc__ and "whitened" in api.numpyro_model.__doc__
    assert " K" in api.tb_budget.__doc__ and "mK" in api.fit.__doc__


@pytest.fixture(scope="module")
def jupiter_i():
    return beaminfer.simulate_scenario(JUPITER_I)


@pytest.mark.slow
def test_simulate_scenario_is_the_simulator_in_memory(jupiter_i, tmp_path):
    from helpers import simulate_one

    (path,) = simulate_one(JUPITER_I, tmp_path)
    assert len(jupiter_i) == 1
    ds = jupiter_i[0]
    on_disk = beaminfer.read_tod(path)
    for name in ("total_mk", "x_t", "y_t"):
        np.testing.assert_array_equal(ds[name].values, on_disk[name].values)
    assert ds.attrs["event"] == "Jupiter I"
    other = beaminfer.simulate_scenario(JUPITER_I, seed=99)[0]
    assert not np.array_equal(other["noise_mk"].values, ds["noise_mk"].values)
    np.testing.assert_array_equal(other["signal_mk"].values, ds["signal_mk"].values)
    # the fit of the Dataset is the fit of the file
    a, b = beaminfer.fit(ds), beaminfer.fit(path)
    np.testing.assert_array_equal(a["_vec"], b["_vec"])
    sig = a["params"]["sigma_arcmin"]
    assert abs(sig["value"] - ds.attrs["true_sigma_arcmin"]) < 4 * sig["error"]
    assert 0.8 < a["chi2_dof"] < 1.2


def _mc_moments(idata, name):
    """Mean, sd and their Monte Carlo standard errors (ArviZ, from the ESS)."""
    import arviz as az

    x = np.asarray(idata.posterior[name])
    x = x[..., 0] if x.ndim == 3 else x
    return (
        float(x.mean()),
        float(x.std(ddof=1)),
        float(az.mcse(x, method="mean")),
        float(az.mcse(x, method="sd")),
    )


@pytest.mark.slow
def test_plain_numpyro_model_gives_the_posterior_of_sample(jupiter_i, tmp_path):
    """``MCMC(NUTS(model))`` on :func:`beaminfer.numpyro_model` against :func:`beaminfer.sample`
    on Jupiter I.

    Tolerance (issue 18): the means within 0.1 posterior sd, the sds within 5 %, each
    widened to 3 combined Monte Carlo standard errors (ArviZ ``mcse``) where those are
    larger. ``sample`` (whitened about the MAP) mixes well: bulk ESS ~ 2500 of 2 x 1000
    draws, MC error of a mean ~0.02 sd and of an sd ~1.4 %. The plain coordinates mix
    the centroid slowly: ESS ~ 300-400 of 2 x 600 draws for dx, dy (x*, y*), MC error
    ~0.05 sd and ~4 %, so for those the bars become ~0.16 sd and ~12 %; the other
    parameters (ESS ~ 1000+) keep 0.1 sd and 5-8 %. Measured on 4 x 1000 vs 2 x 1000
    draws: all means within 0.07 sd, sds within 4 %.
    """
    import arviz as az
    import jax
    from numpyro.infer import MCMC, NUTS, init_to_median

    ours = beaminfer.sample(jupiter_i, chains=2, draws=1000, warmup=200, seed=3)
    fn, kw = beaminfer.numpyro_model(jupiter_i)
    mcmc = MCMC(
        NUTS(fn, dense_mass=True, init_strategy=init_to_median(num_samples=15)),
        num_warmup=400,
        num_samples=600,
        num_chains=2,
        chain_method="vectorized",
        progress_bar=False,
    )
    mcmc.run(jax.random.PRNGKey(0), **kw)
    plain = az.from_numpyro(mcmc)
    assert int(plain.sample_stats["diverging"].sum()) == 0
    assert float(az.rhat(plain, var_names=list(REPORTED)).to_array().max()) < 1.05
    lines = []
    for name in REPORTED:
        m1, s1, e1, es1 = _mc_moments(ours, name)
        m2, s2, e2, es2 = _mc_moments(plain, name)
        mc_mean = float(np.hypot(e1, e2))
        mc_sd = float(np.hypot(es1, es2)) / s1
        lines.append(
            f"{name}: means {m1:.6g} / {m2:.6g} (diff {(m2 - m1) / s1:+.3f} sd, "
            f"MC {mc_mean / s1:.3f} sd), sds {s1:.4g} / {s2:.4g} "
            f"(ratio {s2 / s1:.3f}, MC {mc_sd:.3f})"
        )
        assert abs(m2 - m1) <= max(0.1 * s1, 3 * mc_mean), lines[-1]
        assert abs(s2 / s1 - 1) <= max(0.05, 3 * mc_sd), lines[-1]
    print("\n".join(lines))

    # the budget of the InferenceData is the budget of its file
    path = tmp_path / "posterior.nc"
    ours.to_netcdf(str(path), engine="h5netcdf")
    a = beaminfer.tb_budget(ours, calibration=0.02, sidelobe_fraction=0.0, seed=1)
    b = beaminfer.tb_budget([path], calibration=0.02, sidelobe_fraction=0.0, seed=1)
    ta, tb = a["targets"][0]["t_b_k"], b["targets"][0]["t_b_k"]
    assert ta == tb
    truth = float(jupiter_i[0].attrs["t_b_k"])
    assert abs(ta["median"] - truth) < 3 * ta["sd"]
    assert 0.015 < a["targets"][0]["relative_error"] < 0.03  # the 2 % calibration dominates


def test_budget_refuses_what_is_not_a_posterior():
    from beaminfer.errors import BeamInferError

    with pytest.raises(BeamInferError, match="InferenceData or a posterior file"):
        beaminfer.tb_budget([42])
