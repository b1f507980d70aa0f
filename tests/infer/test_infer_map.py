"""MAP fits, Fisher bounds and the inference's error handling (issue 3)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from beaminfer.errors import TODError
from beaminfer.formats.tod import load_transits
from beaminfer.infer.fisher import fisher_bounds
from beaminfer.infer.fit import fit_map, truth_from_attrs, truth_vector
from beaminfer.infer.models import BeamModel

PARAMS = ("sigma_arcmin", "r", "eps_deg", "x_star", "y_star")


def _fit(paths, kind="elliptical", pointing=False):
    m = BeamModel(kind, load_transits(paths), pointing=pointing)
    return m, fit_map(m)


def _check_within(res, truth, n_sd=3.0):
    for name, pe in res["params"].items():
        vals = np.atleast_1d(pe["value"])
        errs = np.atleast_1d(pe["error"])
        tv = np.atleast_1d(truth[name])
        if name == "eps_deg":  # undefined at r = 1; compared in g1, g2 elsewhere
            continue
        assert np.all(np.abs(vals - tv) < n_sd * errs), (name, vals, tv, errs)


@pytest.mark.parametrize(
    "case,planet,kind",
    [
        ("elliptical", "jupiter", "elliptical"),
        ("circular", "jupiter", "circular"),
        ("elliptical", "saturn", "elliptical"),
        ("circular", "saturn", "circular"),
    ],
)
def test_map_recovers_inputs_with_fisher_errors(tods, case, planet, kind):
    m, res = _fit([tods[(case, planet, 1)]], kind)
    truth = truth_from_attrs(m)
    _check_within(res, truth)
    assert abs(res["chi2_dof"] - 1) < 0.03
    fb = fisher_bounds(m, truth_vector(m))
    for name in ("sigma_arcmin", "x_star", "y_star", "r", "r_k_mk"):
        if name not in res["params"]:
            continue
        e_map = np.atleast_1d(res["params"][name]["error"])
        e_cr = np.atleast_1d(fb["reported"][name]["error"])
        np.testing.assert_allclose(e_map, e_cr, rtol=0.15)


def test_marginal_errors_exceed_conditional_ones(tods):
    """DESIGN.md: at the paper's noise, marginal sigma, r_k errors ~1.4x the conditional."""
    m, _ = _fit([tods[("elliptical", "jupiter", 1)]])
    fb = fisher_bounds(m, truth_vector(m))
    for name in ("log_sigma", "log_r_k"):
        ratio = fb["natural"][name]["marginal"][0] / fb["natural"][name]["conditional"][0]
        assert 1.2 < ratio < 1.7


def test_elliptical_model_on_circular_input_gives_r_one(tods):
    m, res = _fit([tods[("circular", "jupiter", 1)]], "elliptical")
    v = m.unpack(jnp.asarray(res["_vec"]))
    names = [n for n, _ in m.layout()]
    i1, i2 = names.index("g1"), names.index("g2")
    cov = res["_cov"][np.ix_([i1, i2], [i1, i2])]
    g = np.array([float(v["g1"]), float(v["g2"])])
    assert float(g @ np.linalg.solve(cov, g)) < 11.8  # chi2(2 dof) 99.7 %
    assert res["params"]["r"]["value"] - 1 < 3 * math.hypot(*np.sqrt(np.diag(cov)))


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_pointing_error_flagged_by_chi2_and_fixed_by_pointing_model(tods):
    path = [tods[("pointing", "jupiter", 1)]]
    m, plain = _fit(path)
    dof = plain["dof"]
    assert plain["chi2_dof"] > 1 + 5 * math.sqrt(2 / dof)  # clearly above 1
    # whether the plain fit's r is biased depends on the offsets drawn (1.3084 +- 0.0024 with
    # the 2006-01-01 start, 1.3010 +- 0.0023 with 2004-05-01); what always holds is chi2
    # flagging the misfit and the pointing model absorbing it, with honest, wider errors
    _, point = _fit(path, pointing=True)
    r = point["params"]["r"]
    assert abs(r["value"] - 1.3) < 2 * r["error"]
    assert abs(point["chi2_dof"] - 1) < 0.03
    for name in ("sigma_arcmin", "r"):
        assert point["params"][name]["error"] > 2 * plain["params"][name]["error"]


def test_joint_fit_shares_beam_with_own_r_k(tods):
    paths = [tods[("elliptical", "jupiter", 1)], tods[("elliptical", "jupiter", 2)]]
    m, res = _fit(paths)
    truth = truth_from_attrs(m)
    assert len(res["params"]["r_k_mk"]["value"]) == 2
    _check_within(res, truth)
    _, single = _fit(paths[:1])
    assert res["params"]["r"]["error"] < 0.8 * single["params"]["r"]["error"]


def test_log_density_gradient_matches_finite_differences(tods):
    from jax.test_util import check_grads
    from numpyro.infer.util import potential_energy

    m = BeamModel("elliptical", load_transits([tods[("elliptical", "saturn", 1)]]))
    vec = truth_vector(m)
    p = m.unpack(jnp.asarray(vec))
    params = {k: p[k] for k in m.beam_names}
    params["log_r_k"] = jnp.atleast_1d(p["log_r_k"])
    params["g1"] = 0.17
    params["g2"] = -0.08

    def pe(g1, g2, log_sigma, dx):
        q = dict(params, g1=g1, g2=g2, log_sigma=log_sigma, dx_arcmin=dx)
        return potential_energy(m, (), {}, q)

    args = (params["g1"], params["g2"], params["log_sigma"], params["dx_arcmin"])
    check_grads(pe, args, order=1, modes=("rev",), eps=1e-6, atol=1e-3, rtol=1e-4)
    # and at r = 1 exactly, where the parametrization must be smooth
    g = jax.grad(lambda a: pe(a, 0.0, params["log_sigma"], params["dx_arcmin"]))(0.0)
    assert np.isfinite(float(g))


def test_bad_tod_files_give_clear_errors(tmp_path, tods, capsys):
    import xarray as xr

    from beaminfer.cli import main

    bad = tmp_path / "bad.nc"
    bad.write_text("this is not a netCDF file")
    with pytest.raises(TODError, match="not a readable netCDF"):
        load_transits([bad])
    with pytest.raises(TODError, match="not found"):
        load_transits([tmp_path / "missing.nc"])
    ds = xr.load_dataset(tods[("elliptical", "saturn", 1)])
    nan = ds.copy(deep=True)
    nan["total_mk"].values[5] = np.nan
    nan.to_netcdf(tmp_path / "edited.nc", engine="h5netcdf")
    with pytest.raises(TODError, match="do not match their checksum"):
        load_transits([tmp_path / "edited.nc"])
    nan.attrs.pop("data_sha256")  # a file with no checksum (another tool's): the NaN is named
    nan.to_netcdf(tmp_path / "nan.nc", engine="h5netcdf")
    with pytest.raises(TODError, match="NaN"):
        load_transits([tmp_path / "nan.nc"])
    nox = ds.drop_vars("x_t")
    nox.attrs.pop("data_sha256")
    nox.to_netcdf(tmp_path / "nox.nc", engine="h5netcdf")
    with pytest.raises(TODError, match="missing variable 'x_t'"):
        load_transits([tmp_path / "nox.nc"])
    out = tmp_path / "out"
    capsys.readouterr()
    for f in (bad, tmp_path / "nan.nc", tmp_path / "nox.nc"):  # in process: no JAX start each
        code, err = main(["fit", str(f), "--out", str(out)]), capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "error:" in err
    assert not out.exists() or not any(out.iterdir())
