"""The T_b error budget: coverage on simulations, additivity of the shares, agreement with
linear (Fisher) propagation and with an astropy-units evaluation of the formula, and errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from beaminfer.errors import BeamInferError, OutputExistsError
from beaminfer.formats.posterior import PosteriorError
from beaminfer.products.budget import (
    SOURCES,
    BeamDraws,
    BudgetError,
    budget_from_posteriors,
    laplace_draws,
    tb_budget,
    write_budget,
)

T_B_TRUE = 152.0
N_SIMS = 20
F_SL, F_SL_REL, CAL = 0.025, 0.3, 0.01
# IAU 2015 radii and errors (km), independent of beaminfer.constants
R_EQ, R_POL, DR_EQ, DR_POL = 71492.0, 66854.0, 4.0, 10.0
DIST_ERR_BUILTIN_KM = 71700.0  # ERFA eraPlan94 vs DE200, RMS (Jupiter)


@pytest.fixture(scope="module")
def jupiter1(models_dir):
    """Scenario, geometry and the ring ids of Jupiter I (paper scenario, disc = paper)."""
    from beaminfer.config.scenario import load
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.transits import find_transits

    sc = load(models_dir / "paper_jupiter1_elliptical.toml")
    geom = build_geometry(sc)
    found = find_transits(
        geom, "jupiter", sc.beam.x_star, math.radians(sc.scanning.patch_half_width_deg)
    )
    return sc, geom, found


def _sim_fit(sc, geom, rings, number, seed, path, t_b_k, f_sl):
    """Simulate one transit with the given T_b and sidelobe fraction, MAP-fit it; the TOD
    is written to ``path`` and read back, or (``path`` None) fitted from memory."""
    from beaminfer.config.scenario import with_overrides
    from beaminfer.formats.tod import load_transits, write_tod
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.simulate.run import simulate_transit

    sc = with_overrides(sc, beam={"sidelobe_fraction": f_sl}, targets={"t_b_k": {"jupiter": t_b_k}})
    ds = simulate_transit(sc, geom, "jupiter", number, rings, seed)
    if path is not None:
        write_tod(ds, path, force=True)
    model = BeamModel("elliptical", load_transits([ds if path is None else path]))
    return model, fit_map(model)


@pytest.fixture(scope="module")
def coverage_sims(jupiter1):
    """20 seeded Jupiter I simulations. Each draws its true calibration correction c_i
    and sidelobe fraction f_i from the distributions the budget assumes (the data are
    simulated with T_b / c_i and f_i; the truth is T_b = 152 K), then MAP-fits; the beam
    posterior is its Laplace approximation."""
    sc, geom, found = jupiter1
    rng = np.random.default_rng(2000)
    sims = []
    for i in range(N_SIMS):
        c_i = 1.0 + CAL * rng.standard_normal()
        f_i = F_SL * (1.0 + F_SL_REL * rng.standard_normal())
        # from memory: the TOD files' round trip is the formats tests' (5 of 13 s here)
        model, fit = _sim_fit(sc, geom, found[0], 1, 500 + i, None, T_B_TRUE / c_i, f_i)
        sims.append(
            {
                "c": c_i,
                "f_sl": f_i,
                "model": model,
                "fit": fit,
                "draws": laplace_draws(model, fit, n_draws=4000, seed=i),
            }
        )
    return sims


def _beam_only(sim, **kw):
    """Budget with the calibration and sidelobe fraction at their true values, no errors."""
    return tb_budget(
        [sim["draws"]],
        calibration=0.0,
        calibration_factor=sim["c"],
        sidelobe_fraction=sim["f_sl"],
        sidelobe_rel_error=0.0,
        radius_error_scale=0.0,
        distance_error_km=0.0,
        presets=(),
        n_mc=1 << 14,
        **kw,
    )["targets"][0]


def test_coverage_beam_statistics(coverage_sims):
    """Beam-only T_b posteriors (calibration, f_sl at their true values) cover 152 K.

    Tolerance: 9-19 of 20 inside the 68 % interval (binomial(20, 0.68) gives 8 or fewer
    with probability 1.5 %), and the mean squared z-score within the central 95 % of
    chi2_20 / 20, [0.48, 1.71].
    """
    inside, z2 = 0, []
    for sim in coverage_sims:
        t = _beam_only(sim)
        lo, hi = t["t_b_k"]["ci68"]
        inside += lo <= T_B_TRUE <= hi
        z2.append(((t["t_b_k"]["median"] - T_B_TRUE) / t["t_b_k"]["sd"]) ** 2)
        assert t["relative_error"] < 3e-3  # the beam alone fixes T_b to a few 0.1 %
    assert 9 <= inside <= 19, inside
    assert 0.48 <= np.mean(z2) <= 1.71, np.mean(z2)


def test_coverage_full_budget(coverage_sims):
    """With the default error model (1 % calibration, f_sl = 0.025 +- 30 %) and data whose
    true c and f_sl were drawn from it, the 68 % interval covers 152 K (same tolerance)."""
    inside, z2 = 0, []
    for sim in coverage_sims:
        res = tb_budget([sim["draws"]], sidelobe_fraction=F_SL, presets=(), n_mc=1 << 15)
        t = res["targets"][0]
        assert t["disc"] == "paper"  # followed the simulation's convention
        lo, hi = t["t_b_k"]["ci68"]
        inside += lo <= T_B_TRUE <= hi
        z2.append(((t["t_b_k"]["median"] - T_B_TRUE) / t["t_b_k"]["sd"]) ** 2)
    assert 9 <= inside <= 19, inside
    assert 0.48 <= np.mean(z2) <= 1.71, np.mean(z2)


def _laplace_beam_rel_var(sim) -> float:
    """var ln(r_k Omega_main) = var(log_r_k + 2 log_sigma), linear in the natural params."""
    names = [n for n, _ in sim["model"].layout()]
    i_s, i_r = names.index("log_sigma"), names.index("log_r_k")
    cov = sim["fit"]["_cov"]
    return cov[i_r, i_r] + 4 * cov[i_s, i_s] + 4 * cov[i_r, i_s]


def test_total_matches_analytic_combination(coverage_sims):
    """Total relative error of T_b = quadrature sum of the linearised inputs, within 10 %."""
    sim = coverage_sims[0]
    res = tb_budget([sim["draws"]], sidelobe_fraction=F_SL)
    t = res["targets"][0]
    d = t["mean_distance_km"][0]
    analytic = math.sqrt(
        CAL**2
        + (F_SL_REL * F_SL / (1 - F_SL)) ** 2
        + (2 * DR_EQ / R_EQ) ** 2  # paper disc: A = pi R_eq^2
        + (2 * DIST_ERR_BUILTIN_KM / d) ** 2
        + _laplace_beam_rel_var(sim)
    )
    assert 0.011 < analytic < 0.014  # "about 1 %" for the defaults
    assert t["relative_error"] == pytest.approx(analytic, rel=0.10)
    rel68 = (t["t_b_k"]["ci68"][1] - t["t_b_k"]["ci68"][0]) / 2 / t["t_b_k"]["median"]
    assert rel68 == pytest.approx(analytic, rel=0.10)


def test_switching_off_each_term_removes_its_share(coverage_sims):
    draws = coverage_sims[0]["draws"]
    full = tb_budget([draws], distance_error_km=2e5, radius_error_scale=30.0)["targets"][0]
    rows = {r["source"]: r for r in full["rows"]}
    v_full = rows["total"]["variance_ln"]
    jupiter_sources = [s for s in SOURCES if s != "rings"]  # rings: test_planet_disc
    assert "rings" not in rows
    shares = [rows[s]["share"] for s in jupiter_sources]
    assert sum(shares) == pytest.approx(1.0, abs=0.01)
    assert all(s > 1e-4 for s in shares)  # every term contributes here
    for s in jupiter_sources:
        off = tb_budget([draws], distance_error_km=2e5, radius_error_scale=30.0, exclude=[s])
        t_off = off["targets"][0]
        row = next(r for r in t_off["rows"] if r["source"] == s)
        assert row["excluded"] and row["share"] == 0.0
        removed = 1.0 - t_off["rows"][-1]["variance_ln"] / v_full
        assert removed == pytest.approx(rows[s]["share"], abs=0.01), s
    # the beam term splits exactly into r_k, Omega_main and their correlation
    parts = sum(rows[k]["variance_ln"] for k in ("r_k", "omega_main", "correlation"))
    assert parts == pytest.approx(rows["beam"]["variance_ln"], rel=1e-9)
    assert rows["correlation"]["share"] < 0  # amplitude and width anti-correlate


def test_single_sources_have_their_analytic_width(coverage_sims):
    """Each source alone: sd of ln T_b equals its linearised input error (1 %)."""
    draws = coverage_sims[0]["draws"]

    def alone(src, **kw):
        others = [s for s in SOURCES if s != src]
        return tb_budget([draws], exclude=others, sidelobe_fraction=F_SL, presets=(), **kw)[
            "targets"
        ][0]

    assert alone("calibration")["relative_error"] == pytest.approx(CAL, rel=0.01)
    sl = alone("sidelobe")["relative_error"]
    assert sl == pytest.approx(F_SL_REL * F_SL / (1 - F_SL), rel=0.01)
    assert alone("radii")["relative_error"] == pytest.approx(2 * DR_EQ / R_EQ, rel=0.01)
    t = alone("beam")
    assert t["relative_error"] == pytest.approx(
        math.sqrt(_laplace_beam_rel_var(coverage_sims[0])), rel=0.05
    )


def test_central_value_against_astropy_units():
    """T_b of given (r_k, sigma) draws equals r_k <d>^2 Omega_4pi / A evaluated with astropy."""
    import astropy.units as u

    rng = np.random.default_rng(3)
    sig = 14.0 * np.exp(1e-3 * rng.standard_normal(4000))
    rk = 35.8 * np.exp(1e-3 * rng.standard_normal((4000, 1)))
    d_km = 6.3e8
    draws = BeamDraws(sig, rk, ("Jupiter I",), ("jupiter",), (d_km,), disc="oblate")
    res = tb_budget([draws], sidelobe_fraction=0.02, calibration_factor=1.01, presets=())
    t_c = res["targets"][0]["t_b_k"]["central"]
    sig_gm = np.exp(np.mean(np.log(sig))) * u.arcmin
    rk_gm = np.exp(np.mean(np.log(rk))) * u.mK
    omega_4pi = 2 * np.pi * sig_gm.to(u.rad) ** 2 / (1 - 0.02) / u.rad**2 * u.sr
    area = np.pi * (R_EQ * u.km) * (R_POL * u.km)
    expect = (1.01 * rk_gm * (d_km * u.km) ** 2 * omega_4pi / area / u.sr).to(u.K)
    assert t_c == pytest.approx(expect.value, rel=1e-12)
    # the paper's disc: the area pi R_eq^2 lowers T_b by R_pol / R_eq
    paper = tb_budget(
        [draws], sidelobe_fraction=0.02, calibration_factor=1.01, disc="paper", presets=()
    )
    assert paper["targets"][0]["t_b_k"]["central"] == pytest.approx(
        expect.value * R_POL / R_EQ, rel=1e-12
    )


def test_correlation_term_matches_constructed_posterior():
    """Draws with a known ln r_k - ln sigma correlation: the three beam parts are analytic."""
    rng = np.random.default_rng(4)
    s_a, s_y, rho = 1.0e-3, 0.6e-3, -0.7
    cov = [[s_a**2, rho * s_a * s_y], [rho * s_a * s_y, s_y**2]]
    ln_rk, ln_sig = rng.multivariate_normal([math.log(35.8), math.log(14.0)], cov, 20000).T
    draws = BeamDraws(np.exp(ln_sig), np.exp(ln_rk), ("Jupiter I",), ("jupiter",), (6.3e8,))
    t = tb_budget([draws], exclude=["calibration", "sidelobe", "radii", "distance"], presets=())
    rows = {r["source"]: r for r in t["targets"][0]["rows"]}
    # ln Omega = const + 2 ln sigma
    assert rows["r_k"]["variance_ln"] == pytest.approx(s_a**2, rel=0.03)
    assert rows["omega_main"]["variance_ln"] == pytest.approx(4 * s_y**2, rel=0.03)
    assert rows["correlation"]["variance_ln"] == pytest.approx(4 * rho * s_a * s_y, rel=0.05)
    total = s_a**2 + 4 * s_y**2 + 4 * rho * s_a * s_y
    assert rows["total"]["variance_ln"] == pytest.approx(total, rel=0.05)


def test_combined_transits(jupiter1, tmp_path):
    """Two independent transits: the beam term averages down by inverse variance, the
    calibration does not; disagreeing transits are flagged."""
    sc, geom, found = jupiter1
    m1, f1 = _sim_fit(sc, geom, found[0], 1, 7, tmp_path / "j1.nc", T_B_TRUE, 0.0)
    m2, f2 = _sim_fit(sc, geom, found[1], 2, 8, tmp_path / "j2.nc", T_B_TRUE, 0.0)
    d1, d2 = laplace_draws(m1, f1, 4000, 1), laplace_draws(m2, f2, 4000, 2)
    res = tb_budget([d1, d2], same_tb=True, sidelobe_fraction=0.0, presets=())
    assert [t["target"] for t in res["targets"]] == [
        "Jupiter I",
        "Jupiter II",
        "Jupiter (combined)",
    ]
    beam = [next(r for r in t["rows"] if r["source"] == "beam") for t in res["targets"]]
    v1, v2, vc = (b["variance_ln"] for b in beam)
    assert vc == pytest.approx(1.0 / (1.0 / v1 + 1.0 / v2), rel=0.03)
    cal = [next(r for r in t["rows"] if r["source"] == "calibration") for t in res["targets"]]
    assert cal[2]["sigma_pct"] == pytest.approx(100 * CAL, rel=0.01)  # common, not averaged
    comb = res["targets"][2]
    assert comb["relative_error"] >= CAL
    assert comb["consistency"]["p_value"] > 0.001
    assert comb["truth_t_b_k"] == T_B_TRUE and comb["truth_in_ci95"]
    # a 2 % brighter second transit disagrees beyond the beam statistics
    hot = BeamDraws(d2.sigma_arcmin, d2.r_k_mk * 1.02, d2.events, d2.planets, d2.mean_distance_km)
    bad = tb_budget([d1, hot], same_tb=True, presets=())
    assert bad["targets"][2]["consistency"]["p_value"] < 1e-6
    assert any("disagree" in n for n in bad["notes"])


def test_presets_are_the_published_values():
    rng = np.random.default_rng(5)
    draws = BeamDraws(
        14.0 + 0.01 * rng.standard_normal(2000),
        7.85 + 0.03 * rng.standard_normal((2000, 1)),
        ("Saturn I",),
        ("saturn",),
        (1.3e9,),
    )
    comps = tb_budget([draws])["targets"][0]["comparisons"]
    got = {c["preset"]: (c["t_b_k"], c["error_k"]) for c in comps}
    assert got == {"paper": (133.0, 0.0), "planck": (140.0, 1.4)}
    jup = tb_budget([BeamDraws(draws.sigma_arcmin, draws.r_k_mk, ("J",), ("jupiter",), (6e8,))])
    got = {c["preset"]: (c["t_b_k"], c["error_k"]) for c in jup["targets"][0]["comparisons"]}
    assert got == {"paper": (152.0, 0.0), "planck": (144.9, 0.2)}


# -- a real NUTS posterior file, the CLI and the error paths --------------------------------------
@pytest.fixture(scope="module")
def nuts_posterior(jupiter1, tmp_path_factory):
    """A short NUTS posterior (2 chains x 300 draws) of Jupiter I written by to_inference_data."""
    from beaminfer.infer.fisher import fisher_bounds
    from beaminfer.infer.sample import run_nuts, to_inference_data

    sc, geom, found = jupiter1
    out = tmp_path_factory.mktemp("budget_nuts")
    model, fit = _sim_fit(sc, geom, found[0], 1, 11, out / "jupiter_1.nc", T_B_TRUE, F_SL)
    mcmc, info = run_nuts(
        model, chains=2, draws=300, warmup=150, seed=3, progress=False, map_result=fit
    )
    path = out / "posterior.nc"
    to_inference_data(model, mcmc, info).to_netcdf(str(path))
    return path, model, fisher_bounds(model, fit["_vec"])


@pytest.mark.slow
def test_nuts_posterior_matches_fisher_propagation(nuts_posterior):
    """Calibration and sidelobe errors off: the T_b spread is the beam posterior's, equal to
    the linearised Fisher propagation of ln r_k + 2 ln sigma to 10 %."""
    path, model, fisher = nuts_posterior
    res = budget_from_posteriors(
        [path],
        calibration=0.0,
        sidelobe_rel_error=0.0,
        radius_error_scale=0.0,
        distance_error_km=0.0,
    )
    names = [n for n, _ in model.layout()]
    i_s, i_r = names.index("log_sigma"), names.index("log_r_k")
    c = fisher["_cov"]
    fisher_rel = math.sqrt(c[i_r, i_r] + 4 * c[i_s, i_s] + 4 * c[i_r, i_s])
    t = res["targets"][0]
    assert t["relative_error"] == pytest.approx(fisher_rel, rel=0.10)
    assert t["disc"] == "paper" and t["truth_t_b_k"] == T_B_TRUE
    assert res["posteriors"][0]["n_draws"] == 600


def _main(argv, monkeypatch):
    from beaminfer.cli import main

    return main(argv)


def test_cli_outputs(nuts_posterior, tmp_path, monkeypatch, capsys):
    from beaminfer.formats.files import sha256_file

    path = nuts_posterior[0]
    out = tmp_path / "out"
    argv = ["budget", str(path), "--out", str(out), "--n-mc", "4096", "--seed", "7"]
    assert _main(argv, monkeypatch) == 0
    printed = capsys.readouterr().out
    assert (
        "calibration" in printed
        and "Planck-LFI (Maris et al. 2021)" in printed
        and "total" in printed
    )
    doc = json.loads((out / "budget.json").read_text())
    assert doc["beaminfer_version"]
    assert doc["inputs"]["seed"] == 7 and doc["inputs"]["calibration"] == 0.01
    assert doc["posteriors"][0]["sha256"] == sha256_file(path)
    t = doc["targets"][0]
    assert t["t_b_k"]["ci95"][0] < t["t_b_k"]["ci68"][0] < t["t_b_k"]["median"]
    assert not any(k.startswith("_") for k in t)
    csv = (out / "budget.csv").read_text().splitlines()
    assert csv[0].startswith("target,planet,source")
    assert any(line.split(",")[2] == "total" for line in csv[1:])
    assert (out / "budget_shares.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same again without --force: refused, nothing changed
    before = (out / "budget.json").read_bytes()
    assert _main(argv, monkeypatch) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "budget.json").read_bytes() == before
    assert _main([*argv, "--force", "--preset", "none"], monkeypatch) == 0
    assert not list(out.glob(".*.part"))


def test_errors(nuts_posterior, tmp_path, monkeypatch, capsys):
    import xarray as xr

    path = nuts_posterior[0]
    post = xr.load_dataset(path, group="posterior", engine="h5netcdf")
    no_rk = tmp_path / "no_rk.nc"
    post.drop_vars(["r_k_mk", "log_r_k"]).to_netcdf(no_rk, group="posterior", engine="h5netcdf")
    with pytest.raises(PosteriorError, match="no r_k_mk"):
        budget_from_posteriors([no_rk])
    with pytest.raises(PosteriorError, match="not found"):
        budget_from_posteriors([tmp_path / "missing.nc"])
    junk = tmp_path / "junk.nc"
    junk.write_text("not netcdf")
    with pytest.raises(PosteriorError, match="not an ArviZ posterior"):
        budget_from_posteriors([junk])
    with pytest.raises(BudgetError, match="sidelobe_fraction must be >= 0"):
        budget_from_posteriors([path], sidelobe_fraction=-0.01)
    with pytest.raises(BudgetError, match="calibration must be >= 0"):
        budget_from_posteriors([path], calibration=-0.01)
    with pytest.raises(BudgetError, match="exclude"):
        budget_from_posteriors([path], exclude=["gain"])
    with pytest.raises(BudgetError, match="given twice"):
        budget_from_posteriors([path, path])
    for bad in (["--sidelobe-fraction", "-0.02"], ["--calibration", "-1"]):
        assert _main(["budget", str(path), "--out", str(tmp_path), *bad], monkeypatch) == 2
        err = capsys.readouterr().err
        assert err.startswith("beaminfer budget: error:") and len(err.strip().splitlines()) == 1
    assert _main(["budget", str(no_rk), "--out", str(tmp_path)], monkeypatch) == 2
    assert "no r_k_mk" in capsys.readouterr().err
    assert issubclass(PosteriorError, BeamInferError) and issubclass(BudgetError, BeamInferError)


def test_write_refuses_existing(coverage_sims, tmp_path):
    res = tb_budget([coverage_sims[0]["draws"]], n_mc=4096)
    paths = write_budget(res, tmp_path)
    assert [p.name for p in paths] == ["budget.json", "budget.csv", "budget_shares.png"]
    with pytest.raises(OutputExistsError):
        write_budget(res, tmp_path)


def test_sidelobe_fraction_defaults_to_the_datas(coverage_sims):
    """Without sidelobe_fraction the budget takes the f_sl the data were simulated with (as
    ``beaminfer run`` does), says so, and a given value overrides it; data that record none
    get the documented 0.025 with a note."""
    sim = coverage_sims[0]
    draws = sim["draws"]
    assert draws.meta["sim_sidelobe_fraction"] == pytest.approx(sim["f_sl"])
    res = tb_budget([draws], presets=(), n_mc=4096)
    assert res["inputs"]["sidelobe_fraction"] == pytest.approx(sim["f_sl"])
    assert any(n.startswith(f"f_sl = {sim['f_sl']:g} from the data") for n in res["notes"])
    given = tb_budget([draws], sidelobe_fraction=0.01, presets=(), n_mc=4096)
    assert given["inputs"]["sidelobe_fraction"] == 0.01
    assert not any("from the data" in n for n in given["notes"])
    # T_b scales by (1 - f_given) / (1 - f_data) at the central values
    ratio = given["targets"][0]["t_b_k"]["central"] / res["targets"][0]["t_b_k"]["central"]
    assert ratio == pytest.approx((1 - sim["f_sl"]) / (1 - 0.01), rel=1e-9)
    bare = BeamDraws(
        draws.sigma_arcmin, draws.r_k_mk, draws.events, draws.planets, draws.mean_distance_km
    )
    res = tb_budget([bare], presets=(), n_mc=4096)
    assert res["inputs"]["sidelobe_fraction"] == 0.025
    assert any("f_sl = 0.025 assumed" in n for n in res["notes"])


def test_sphere_solid_angle_and_the_plane_beside_it():
    """Draws with a beam centre: Omega_main on the sphere (quadrature of the beam, not the
    closed form), the paper's plane integral recorded beside it, T_b higher by <1/z>."""
    from beaminfer.instrument.beams import GaussianBeam
    from beaminfer.instrument.solid_angle import sphere_solid_angle_sr
    from beaminfer.products.budget.draws import sphere_factor

    rng = np.random.default_rng(5)
    n = 4000
    sig = 14.0 * np.exp(1e-3 * rng.standard_normal(n))
    rk = 35.8 * np.exp(1e-3 * rng.standard_normal((n, 1)))
    x0, y0 = -5.76035e-2, 7.91971e-2
    fac = sphere_factor(sig, x0, y0, 1.3, 0.0)
    base = BeamDraws(sig, rk, ("Jupiter I",), ("jupiter",), (6.3e8,), disc="oblate")
    withc = BeamDraws(
        sig, rk, ("Jupiter I",), ("jupiter",), (6.3e8,), disc="oblate", sphere_factor=fac
    )
    kw = {"sidelobe_fraction": 0.0, "presets": (), "n_mc": 1 << 12}
    plane, sphere = (tb_budget([d], **kw)["targets"][0] for d in (base, withc))
    sig_gm = float(np.exp(np.mean(np.log(sig))))
    beam = GaussianBeam(sig_gm, 1.3, 0.0, x0, y0)
    om_s, om_p = sphere_solid_angle_sr(beam.response, x0, y0, 0.06, 601)
    assert sphere["solid_angle"] == "sphere" and plane["solid_angle"] == "plane"
    ratio = sphere["t_b_k"]["central"] / plane["t_b_k"]["central"]
    assert ratio == pytest.approx(om_s / om_p, rel=2e-6)
    assert ratio == pytest.approx(1.00483, abs=5e-5)
    assert sphere["t_b_k_plane_central"] == pytest.approx(plane["t_b_k"]["central"], rel=1e-12)
    assert sphere["omega_main_sr"]["plane"][0] == pytest.approx(om_p, rel=1e-5)


def _radiometer_draws(n_transits: int, radiometer: str, seed: int) -> BeamDraws:
    rng = np.random.default_rng(seed)
    n = 2000
    sig = 14.0 * np.exp(1e-4 * rng.standard_normal(n))
    rk = 35.8 * np.exp(1e-4 * rng.standard_normal((n, n_transits)))
    return BeamDraws(
        sig,
        rk,
        tuple(f"{radiometer} {k}" for k in range(n_transits)),
        ("jupiter",) * n_transits,
        (6.3e8,) * n_transits,
        disc="oblate",
        radiometers=(radiometer,) * n_transits,
    )


@pytest.mark.parametrize("n_transits", [1, 4])
def test_calibration_common_to_a_radiometer_is_not_averaged_down(n_transits):
    """Two radiometers, each with its own 1 % calibration error common to all its transits:
    the channel T_b's calibration error is 1 %/sqrt(2) whatever the number of transits
    (averaged over the two radiometers, never over transits); one channel-wide error: 1 %."""
    draws = [_radiometer_draws(n_transits, name, i) for i, name in enumerate(("LFI-27M", "27S"))]
    kw = {"sidelobe_fraction": 0.0, "same_tb": True, "presets": (), "n_mc": 1 << 16}
    by_rad = tb_budget(draws, calibration_scope="radiometer", **kw)["targets"][-1]
    channel = tb_budget(draws, **kw)["targets"][-1]
    assert by_rad["combined"] and len(by_rad["events"]) == 2 * n_transits

    def cal(t):
        return next(r for r in t["rows"] if r["source"] == "calibration")

    assert cal(by_rad)["sigma_pct"] == pytest.approx(1.0 / math.sqrt(2), rel=0.02)
    assert cal(channel)["sigma_pct"] == pytest.approx(1.0, rel=0.02)
    # the beam statistics do average down; the calibration dominates more with more transits
    assert cal(by_rad)["share"] > 0.9


def test_calibration_scope_is_checked():
    with pytest.raises(BudgetError, match="calibration_scope"):
        tb_budget([_radiometer_draws(1, "a", 0)], calibration_scope="transit")
