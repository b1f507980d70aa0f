"""No silent wrong answer from the inference (issue 14): a posterior that is the prior,
a beam wider than the patch, missing or non-finite pointing / smearing inputs, a
chi2/DOF outside its band, epsilon's circular statistics, and one-line errors for
inputs that used to give tracebacks (every sample flagged, missing truths, another
model's programs in the cache)."""

from __future__ import annotations

import json

import arviz as az
import numpy as np
import pytest
from helpers import MODELS, simulate_one

from beaminfer.beams.axes import axis_centred, axis_mean_deg
from beaminfer.cli import main
from beaminfer.errors import BeamInferError, TODError
from beaminfer.formats.tod import load_transit, read_tod, write_tod
from beaminfer.infer import checks, programs
from beaminfer.infer.fit import fit_map, format_table, truth_from_attrs, truth_vector
from beaminfer.infer.models import BeamModel
from beaminfer.infer.products import build_model
from beaminfer.infer.sample import posterior_draws, run_nuts, summarize


@pytest.fixture(scope="module")
def jupiter_path(tmp_path_factory):
    """Paper Jupiter I (elliptical beam), simulated once."""
    out = tmp_path_factory.mktemp("jupiter1")
    return simulate_one(MODELS / "paper_jupiter1_elliptical.toml", out)[0]


@pytest.fixture(scope="module")
def jupiter_fit(jupiter_path):
    m = build_model([jupiter_path], "elliptical")
    return m, fit_map(m)


@pytest.fixture
def ds(jupiter_path):
    """A fresh in-memory copy of the TOD."""
    return read_tod(jupiter_path).copy(deep=True)


def _fit_cli(tod, out, *options):
    return main(["fit", str(tod), "--out", str(out), *map(str, options)])


def _refused(capsys, rc, out, pattern):
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "error:" in err and pattern in err, err
    assert not out.exists() or not any(out.iterdir())


# -- 1. a posterior that is the prior ---------------------------------------------------------
def test_valid_fit_records_its_contraction(jupiter_fit):
    _, fit = jupiter_fit
    c = fit["contraction"]
    assert fit["constrained"] is True
    for name in ("dx_arcmin", "dy_arcmin", "log_sigma", "g1", "g2"):
        assert 0.999 < c[name] <= 1.0, (name, c[name])
    assert 0.999 < c["log_r_k"][0] <= 1.0
    assert fit["warnings"] == [] and fit["chi2_outside_band"] is False


def test_contraction_is_one_minus_the_variance_ratio(jupiter_fit):
    """Independently: the Hessian covariance's diagonal against the prior's sd."""
    m, fit = jupiter_fit
    _, sd = m.prior_vectors()
    var = np.diag(fit["_cov"])
    names = [n for n, _ in m.layout()]
    i = names.index("log_sigma")
    assert fit["contraction"]["log_sigma"] == pytest.approx(1 - var[i] / sd[i] ** 2, rel=1e-12)
    assert sd[i] == m.priors.sigma_log_sd


def test_fit_refuses_a_tod_without_planet_signal(ds, tmp_path, capsys):
    ds["total_mk"] = ds["noise_mk"]  # the planet's signal scaled to 0
    with pytest.raises(checks.UnconstrainedError, match="do not constrain the beam"):
        fit_map(build_model([ds], "elliptical"))
    # asked to go on: a loud warning, and the record says so
    capsys.readouterr()
    fit = fit_map(build_model([ds], "elliptical"), strict=False)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "warning" in err and "log_sigma" in err
    assert fit["constrained"] is False
    assert fit["contraction"]["log_sigma"] < checks.CONTRACTION_MIN
    # the command: one line, nothing written
    tod = tmp_path / "nosignal.nc"
    write_tod(ds, tod)
    out = tmp_path / "out"
    _refused(capsys, _fit_cli(tod, out), out, "do not constrain the beam")


def test_draws_contraction_of_a_posterior_that_is_the_prior():
    """summarize flags a posterior whose beam draws are as wide as the prior."""
    rng = np.random.default_rng(1)
    contr = {"dx_arcmin": 0.02, "dy_arcmin": 0.01, "log_sigma": -0.03, "log_r_k": [0.1]}
    idata = az.from_dict(
        posterior={"sigma_arcmin": 14 * np.exp(0.2 * rng.standard_normal((2, 200)))},
        sample_stats={"diverging": np.zeros((2, 200), bool)},
    )
    idata.posterior.attrs["contraction_json"] = json.dumps(contr)
    _, diag = summarize(idata, quiet=True)
    assert diag["constrained"] is False and diag["contraction"] == contr
    assert "do not constrain" in diag["warnings"][0]


# -- 2. a beam much wider than the patch -------------------------------------------------------
def test_beam_wider_than_the_patch_is_refused(ds, jupiter_fit):
    _, fit = jupiter_fit
    assert fit["patch"]["patch_half_width_deg"] == 4.15  # recorded by the simulator
    ds.attrs["patch_half_width_deg"] = 0.5
    with pytest.raises(checks.PatchTooSmallError) as exc:
        fit_map(build_model([ds], "elliptical"))
    msg = str(exc.value)
    sigma_plus = fit["params"]["sigma_arcmin"]["value"] * np.sqrt(fit["params"]["r"]["value"])
    assert "patch_half_width_deg = 0.5 deg" in msg and f"{sigma_plus:.4g} arcmin" in msg


def test_patch_of_an_older_tod_from_its_scenario(ds):
    del ds.attrs["patch_half_width_deg"]
    assert checks.patch_half_width_deg(ds.attrs) == 4.15  # the embedded scenario's
    ds.attrs["scenario_toml"] = ""
    assert checks.patch_half_width_deg(ds.attrs) is None
    assert checks.patch_check({"sigma_arcmin": 300.0}, ds.attrs) is None
    rec = checks.patch_check({"sigma_arcmin": 300.0, "r": 1.0}, {"patch_half_width_deg": 4.15})
    assert rec["too_small"] and rec["needed_deg"] == pytest.approx(3.4 * 300 / 60)


# -- 3. / 7. pointing and smearing inputs ------------------------------------------------------
@pytest.mark.parametrize(
    "option,name", [("pointing", "jac_y_d1"), ("smearing", "smear_x")], ids=["jac", "smear"]
)
def test_missing_optional_variable_is_required_by_its_option(ds, option, name, tmp_path, capsys):
    ds = ds.drop_vars(name)
    BeamModel("elliptical", [load_transit(ds)])  # not needed without the option
    with pytest.raises(TODError, match=f"'{name}' is missing.*--{option}"):
        build_model([ds], "elliptical", **{option: True})
    tod = tmp_path / "lacking.nc"
    write_tod(ds, tod)
    out = tmp_path / "out"
    _refused(capsys, _fit_cli(tod, out, f"--{option}"), out, f"'{name}' is missing")


@pytest.mark.parametrize(
    "option,name", [("pointing", "jac_x_d2"), ("smearing", "smear_y")], ids=["jac", "smear"]
)
def test_non_finite_optional_variable(ds, option, name, tmp_path, capsys):
    ds[name].values[[10, 20, 30]] = [np.nan, np.inf, np.nan]
    with pytest.raises(TODError, match=f"'{name}' has 3 NaN/inf values.*--{option}"):
        build_model([ds], "elliptical", **{option: True})
    tod = tmp_path / "nan.nc"
    write_tod(ds, tod)
    out = tmp_path / "out"
    _refused(capsys, _fit_cli(tod, out, f"--{option}"), out, "NaN/inf")


# -- 4. the data checksum ----------------------------------------------------------------------
def test_garbage_in_total_mk_fails_the_checksum(jupiter_path, tmp_path, capsys):
    import xarray as xr

    ds = xr.load_dataset(jupiter_path, engine="h5netcdf")
    assert len(ds.attrs["data_sha256"]) == 64
    idx = np.random.default_rng(2).choice(ds.sizes["sample"], 200, replace=False)
    ds["total_mk"].values[idx] = np.random.default_rng(3).uniform(-5, 50, 200)
    bad = tmp_path / "garbage.nc"
    ds.to_netcdf(bad, engine="h5netcdf")  # edited outside beaminfer: the old checksum stays
    with pytest.raises(TODError, match="data do not match their checksum"):
        read_tod(bad)
    out = tmp_path / "out"
    _refused(capsys, _fit_cli(bad, out), out, "do not match their checksum")


def test_tod_without_checksum_still_reads(jupiter_path, tmp_path):
    import hashlib

    import xarray as xr

    ds = xr.load_dataset(jupiter_path, engine="h5netcdf")
    text = ds.attrs["scenario_toml"]
    assert ds.attrs["scenario_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    del ds.attrs["data_sha256"]
    old = tmp_path / "old.nc"
    ds.to_netcdf(old, engine="h5netcdf")
    again = read_tod(old)
    assert "data_sha256" not in again.attrs
    np.testing.assert_array_equal(again["total_mk"].values, ds["total_mk"].values)
    # a TOD rewritten by write_tod carries the checksum of what it holds
    new = write_tod(again, tmp_path / "new.nc")
    assert read_tod(new).attrs["data_sha256"] == read_tod(jupiter_path).attrs["data_sha256"]


# -- 5. chi2/DOF far from 1 --------------------------------------------------------------------
def test_chi2_outside_its_band_warns(ds, capsys):
    ds.attrs["noise_sigma_mk"] = 0.5 * float(ds.attrs["noise_sigma_mk"])  # wrong noise level
    capsys.readouterr()
    fit = fit_map(build_model([ds], "elliptical"))
    err = capsys.readouterr().err
    dof = fit["dof"]
    half = 5 * np.sqrt(2 / dof)
    assert fit["chi2_outside_band"] is True
    assert fit["chi2_band"] == pytest.approx([1 - half, 1 + half])
    assert err.count("\n") == 1 and f"chi2/DOF = {fit['chi2_dof']:.4g}" in err
    assert "5 sqrt(2/DOF)" in err and "correlated" in err and "misfit" in err
    assert fit["warnings"] and "chi2/DOF" in fit["warnings"][0]


def test_chi2_band_in_the_summary():
    idata = az.from_dict(
        posterior={"sigma_arcmin": np.full((2, 50), 14.0) + np.arange(100).reshape(2, 50)},
        sample_stats={"diverging": np.zeros((2, 50), bool)},
    )
    idata.posterior.attrs.update(map_chi2_dof=1.2, map_dof=5000.0)
    _, diag = summarize(idata)
    assert diag["chi2_outside_band"] is True and diag["chi2_dof"] == 1.2
    assert diag["chi2_band"][1] == pytest.approx(1 + 5 * np.sqrt(2 / 5000))


# -- 6. epsilon's circular statistics ----------------------------------------------------------
def _eps_idata(centre, sd, seed=0, shape=(4, 500)):
    e = centre + sd * np.random.default_rng(seed).standard_normal(shape)
    wrapped = np.mod(e + 90.0, 180.0) - 90.0  # as params.reported gives them: (-90, 90]
    wrapped = np.where(wrapped == -90.0, 90.0, wrapped)
    return az.from_dict(
        posterior={"eps_deg": wrapped, "r": 1.3 + 0.01 * e / sd},
        sample_stats={"diverging": np.zeros(shape, bool)},
    ), e


@pytest.mark.parametrize("centre", [-89.95, 89.5, 90.0, 0.0])
def test_eps_summary_straddling_90_deg(centre):
    idata, e = _eps_idata(centre, 0.91)
    df, diag = summarize(idata)
    row = df.loc["eps_deg"]
    # independent: linear moments of the unwrapped draws, brought into (-90, 90]
    want = np.mod(e.mean() + 90.0, 180.0) - 90.0
    want = 90.0 if want == -90.0 else want
    assert -90.0 < row["mean"] <= 90.0
    assert row["mean"] == pytest.approx(want, abs=1e-9)
    assert row["sd"] == pytest.approx(e.std(ddof=1), rel=1e-9)
    assert row["hdi_97%"] - row["hdi_3%"] == pytest.approx(
        np.diff(az.hdi(e.ravel(), hdi_prob=0.94))[0], rel=1e-9
    )
    assert row["r_hat"] < 1.01 and list(df.index) == ["r", "eps_deg"]
    assert diag["eps_deg_statistics"].startswith("circular")


def test_eps_summary_unchanged_away_from_90_deg():
    """Draws within 90 deg of their mean: the row is ArviZ's linear one, bit for bit."""
    idata, _ = _eps_idata(30.0, 2.0)
    df, _ = summarize(idata)
    lin = az.summary(idata, var_names=["eps_deg"], hdi_prob=0.94, round_to="none")
    assert df.loc["eps_deg"].equals(lin.loc["eps_deg"])


def test_axis_helpers():
    assert axis_mean_deg([89.0, -89.0]) == pytest.approx(90.0)
    assert axis_mean_deg([10.0, 30.0]) == pytest.approx(20.0)
    np.testing.assert_allclose(axis_centred([-89.5, 89.5, -10.0], 90.0), [90.5, 89.5, 170.0])
    x = np.array([12.25, -3.5])
    assert axis_centred(x, 5.0).tobytes() == x.tobytes()


def test_report_shows_eps_on_the_summary_branch():
    from beaminfer.report.html import parameter_rows, shown_posterior

    idata, _ = _eps_idata(-89.95, 0.91)
    df, _ = summarize(idata)
    post = {k: df.loc[k].to_dict() for k in df.index}
    shown = shown_posterior(idata, post)
    eps = shown.posterior["eps_deg"].values
    assert abs(eps.mean() - post["eps_deg"]["mean"]) < 1e-9 and eps.std() < 1.0
    assert np.abs(idata.posterior["eps_deg"].values).max() > 89  # the original is untouched
    fit = {"params": {"eps_deg": {"value": 89.9, "error": 0.9}}}
    fisher = {"reported": {"eps_deg": {"error": 0.9}}}
    (row,) = parameter_rows(fit, {"parameters": post}, fisher, {"eps_deg": 89.5})
    assert row["map"] == pytest.approx(-90.1) and row["input"] == pytest.approx(-90.5)


def test_saturn_eps_near_90_end_to_end(tmp_path):
    """Saturn with eps = 89.5 deg: the posterior's summary agrees with the MAP's axis."""
    from beaminfer.infer.sample import to_inference_data

    tod = simulate_one(
        MODELS / "paper_saturn1_elliptical.toml",
        tmp_path,
        beam={"eps_deg": 89.5},
    )[0]
    m = build_model([tod], "elliptical")
    fit = fit_map(m)
    res, info = run_nuts(m, chains=2, draws=300, warmup=200, seed=1, progress=False, map_result=fit)
    df, _ = summarize(to_inference_data(m, res, info))
    row = df.loc["eps_deg"]
    eps_map, err = fit["params"]["eps_deg"]["value"], fit["params"]["eps_deg"]["error"]
    assert row["sd"] == pytest.approx(err, rel=0.3)
    gap = axis_centred(row["mean"], eps_map) - eps_map
    assert abs(gap) < 0.5 * row["sd"]
    assert abs(axis_centred(row["mean"], 89.5) - 89.5) < 4 * row["sd"]
    raw = posterior_draws(m, res)["eps_deg"]
    assert raw.min() < -80 and raw.max() > 80  # the draws do straddle +-90 deg


# -- 7. tracebacks that became one-line errors -------------------------------------------------
@pytest.mark.parametrize("command", ["fit", "sample"])
def test_every_sample_flagged(ds, tmp_path, capsys, command):
    ds["flags"].values[:] = 1
    with pytest.raises(BeamInferError, match="every sample is flagged"):
        build_model([ds], "elliptical")
    tod = tmp_path / "flagged.nc"
    write_tod(ds, tod)
    out = tmp_path / "out"
    rc = main([command, str(tod), "--out", str(out), *(["--quiet"] if command == "sample" else [])])
    _refused(capsys, rc, out, "every sample is flagged")


def test_missing_truths_are_left_out(ds, tmp_path, capsys):
    for key in ("true_r_k_mk", "true_eps_deg"):
        del ds.attrs[key]
    m = BeamModel("elliptical", [load_transit(ds)])
    truth = truth_from_attrs(m)
    assert "r_k_mk" not in truth and "eps_deg" not in truth
    assert truth["sigma_arcmin"] == ds.attrs["true_sigma_arcmin"] and truth_vector(m) is None
    tod = tmp_path / "fewer_truths.nc"
    write_tod(ds, tod)
    out = tmp_path / "out"
    capsys.readouterr()
    assert _fit_cli(tod, out) == 0, capsys.readouterr().err
    table = json.loads((out / "fit_elliptical.json").read_text())["table"]
    rows = {line.split()[0]: line.split() for line in table.splitlines()[2:-1]}
    assert len(rows["sigma_arcmin"]) == 4 and len(rows["eps_deg"]) == 3
    assert format_table({**json.loads((out / "fit_elliptical.json").read_text())}, truth) == table


def test_another_models_programs_under_a_cache_key_are_retraced(
    jupiter_path, jupiter_fit, tmp_path, monkeypatch
):
    """A well-formed program of the circular model under the elliptical model's key."""
    import shutil

    kw = dict(chains=2, draws=20, warmup=20, seed=2, progress=False)
    length = programs.chunk_length(20, 20)
    circular = build_model([jupiter_path], "circular")
    fits = {"circular": (circular, fit_map(circular)), "elliptical": jupiter_fit}
    bases = {}
    for kind, (m, fit) in fits.items():
        w = m.whiten(fit["_vec"], fit["_cov"])
        key = (programs.structure(w), 2, length, 20, 0.8)
        bases[kind] = programs.ProgramCache(tmp_path / kind).disk_base(key)
    m, fit = fits["circular"]
    run_nuts(m, map_result=fit, program_cache=programs.ProgramCache(tmp_path / "circular"), **kw)
    target = bases["elliptical"]
    target.parent.mkdir(parents=True)
    for suffix in (".init", ".chunk"):
        shutil.copy(bases["circular"].with_suffix(suffix), target.with_suffix(suffix))

    traced = []
    real_trace = programs._trace
    monkeypatch.setattr(programs, "_trace", lambda *a: traced.append(a) or real_trace(*a))
    m, fit = fits["elliptical"]
    first = run_nuts(m, map_result=fit, program_cache=programs.ProgramCache(target.parent), **kw)
    assert len(traced) == 1  # the wrong programs were not used but retraced ...
    assert first[0].z.shape == (2, 20, 6) and np.isfinite(first[0].z).all()
    again = run_nuts(m, map_result=fit, program_cache=programs.ProgramCache(target.parent), **kw)
    assert len(traced) == 1  # ... and overwritten: the next process loads them
    np.testing.assert_array_equal(again[0].z, first[0].z)
