"""Beam model selection (issue 16): the hermite beam's solid angle on the sphere, the
``--model auto`` order sequence, and what the chosen model recovers.

Fast by construction: MAP fits with Laplace posteriors (the full NUTS checks are in
benchmarks/bench_beam_models.py and docs/beams.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.beams import registry, shapelets
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN
from beaminfer.infer.physics import hermite_response
from beaminfer.instrument.solid_angle import gaussian_sphere_solid_angle_sr
from beaminfer.instrument.solid_angle import sphere_solid_angle_sr as grid_quadrature


# -- the solid angle of a hermite beam on the sphere ------------------------------------------
def test_hermite_sphere_solid_angle_at_zero_coefficients_is_the_gaussians():
    sigma, g1, g2 = 14.0 * RAD_PER_ARCMIN, 0.2, -0.1
    zero = {k: 0.0 for k in shapelets.coefficient_names(4)}
    sphere, plane = shapelets.sphere_solid_angle_sr(
        sigma, g1, g2, DESIGN_X_STAR, DESIGN_Y_STAR, zero, 4
    )
    r, eps = math.exp(math.hypot(g1, g2)), 0.5 * math.atan2(g2, g1)
    sp, sm = sigma * math.sqrt(r), sigma / math.sqrt(r)
    assert plane == pytest.approx(2 * math.pi * sigma**2, rel=1e-12)
    closed = gaussian_sphere_solid_angle_sr(sp, sm, eps, DESIGN_X_STAR, DESIGN_Y_STAR)
    assert sphere == pytest.approx(float(closed), rel=1e-9)
    assert sphere / plane - 1 == pytest.approx(0.00483, abs=5e-5)


@pytest.mark.parametrize("order,x0,y0", [(5, DESIGN_X_STAR, DESIGN_Y_STAR), (6, 0.3, -0.25)])
def test_hermite_sphere_solid_angle_against_an_independent_quadrature(order, x0, y0):
    rng = np.random.default_rng(order)
    coeffs = {k: rng.normal(0, 0.08) for k in shapelets.coefficient_names(order)}
    sigma, g1, g2 = 20.0 * RAD_PER_ARCMIN, 0.25, 0.1

    def response(x, y):
        return hermite_response(x - x0, y - y0, sigma, g1, g2, coeffs, order, np)

    ref_sphere, ref_plane = grid_quadrature(response, x0, y0, 14 * sigma, n=401)
    sphere, plane = shapelets.sphere_solid_angle_sr(sigma, g1, g2, x0, y0, coeffs, order)
    assert plane == pytest.approx(ref_plane, rel=1e-9)
    assert plane == pytest.approx(
        2 * math.pi * sigma**2 * shapelets.plane_integral_factor(coeffs, order), rel=1e-10
    )
    assert sphere == pytest.approx(ref_sphere, rel=1e-9)
    # the odd modes move the beam's centroid, which the sphere sees (1/z has a gradient):
    # the sphere/plane ratio differs from the Gaussian part's
    zero = dict.fromkeys(coeffs, 0.0)
    s0, p0 = shapelets.sphere_solid_angle_sr(sigma, g1, g2, x0, y0, zero, order)
    assert abs(sphere / plane - s0 / p0) > 1e-6


def test_hermite_sphere_solid_angle_is_vectorised_over_draws():
    rng = np.random.default_rng(0)
    n = 50
    names = shapelets.coefficient_names(4)
    coeffs = {k: rng.normal(0, 0.05, n) for k in names}
    sig = rng.uniform(13, 15, n) * RAD_PER_ARCMIN
    g1, g2 = rng.normal(0, 0.1, (2, n))
    sphere, plane = shapelets.sphere_solid_angle_sr(
        sig, g1, g2, DESIGN_X_STAR, DESIGN_Y_STAR, coeffs, 4
    )
    assert sphere.shape == plane.shape == (n,)
    k = 17
    one = shapelets.sphere_solid_angle_sr(
        sig[k], g1[k], g2[k], DESIGN_X_STAR, DESIGN_Y_STAR, {c: coeffs[c][k] for c in names}, 4
    )
    assert sphere[k] == pytest.approx(float(one[0]), rel=1e-13)


def test_budget_takes_the_hermite_beams_own_plane_and_sphere_integrals():
    from beaminfer.products.budget import tb_budget
    from beaminfer.products.budget.draws import BeamDraws, hermite_factors

    rng = np.random.default_rng(4)
    n = 400
    sig = rng.normal(14.0, 0.02, n)
    draws = {
        "sigma_arcmin": sig,
        "g1": rng.normal(0.26, 0.003, n),
        "g2": rng.normal(0.0, 0.003, n),
        "x_star": np.full(n, DESIGN_X_STAR),
        "y_star": np.full(n, DESIGN_Y_STAR),
    }
    draws.update({k: rng.normal(0.0, 0.002, n) for k in shapelets.coefficient_names(4)})
    draws["a40"] = rng.normal(0.05, 0.002, n)  # an even mode: raises the plane integral
    sphere_fac, plane_fac = hermite_factors(draws, 4)
    assert np.all(plane_fac > 1.01) and np.all(np.abs(sphere_fac - 1.00483) < 1e-4)
    common = dict(
        r_k_mk=rng.normal(35.0, 0.05, n),
        events=("Jupiter I",),
        planets=("jupiter",),
        mean_distance_km=(7.8e8,),
        disc="paper",
    )
    base = BeamDraws(sigma_arcmin=sig, sphere_factor=sphere_fac, **common)
    herm = BeamDraws(sigma_arcmin=sig, sphere_factor=sphere_fac, plane_factor=plane_fac, **common)
    t0, t1 = (tb_budget([d], calibration=0.0)["targets"][0] for d in (base, herm))
    ratio = t1["t_b_k"]["central"] / t0["t_b_k"]["central"]
    assert ratio == pytest.approx(float(np.exp(np.mean(np.log(plane_fac)))), rel=1e-6)
    om = t1["omega_main_sr"]
    plane = 2 * math.pi * (sig * RAD_PER_ARCMIN) ** 2 * plane_fac
    assert om["plane"][0] == pytest.approx(float(np.exp(np.mean(np.log(plane)))), rel=1e-9)
    assert om["sphere"][0] / om["plane"][0] == pytest.approx(1.00483, abs=1e-4)


# -- the order sequence of --model auto: the stopping rule on known elpd -----------------------
def _fake_posterior(kind, mean_per_ring, seed):
    import arviz as az

    from beaminfer.infer.params import BEAM_NAMES

    rng = np.random.default_rng(seed)
    ll = mean_per_ring + 0.2 * rng.standard_normal((2, 300, mean_per_ring.size))
    idata = az.from_dict(
        posterior={n: rng.normal(size=(2, 300)) for n in BEAM_NAMES[kind]},
        log_likelihood={"obs_0": ll},
        dims={"obs_0": ["ring_0"]},
    )
    idata.posterior.attrs.update({"model": kind, "pointing": 0})
    return idata


def test_sequence_goes_past_one_idle_order_stops_after_two_and_keeps_loos_choice():
    from beaminfer.workflow.select import candidates, select_sequence

    rng = np.random.default_rng(2)
    base = rng.normal(-50.0, 3.0, 80)
    g3 = rng.normal(3.0, 1.0, 80)  # elpd per ring over the elliptical model's
    g5 = g3 + rng.normal(1.0, 0.5, 80)
    gain = {
        "elliptical": 0.0,
        "hermite3": g3,
        "hermite4": g3,  # no gain over hermite3
        "hermite5": g5,  # a real one again (the sequence must not have stopped at 4)
        "hermite6": g5,
        "hermite7": g5,
        "hermite8": g5 + 9.0,  # never reached
    }
    asked = []

    def posterior_of(kind):
        asked.append(kind)
        return _fake_posterior(kind, base + gain[kind], len(asked))

    sel = select_sequence(posterior_of)
    assert asked == candidates()[:6] == sel.fitted
    assert sel.selected == "hermite7"  # the richest model as good as the best (5, 6, 7)
    assert sel.comparison.agreement["loo_equivalent"] == ["hermite5", "hermite6", "hermite7"]
    assert [h["improves"] for h in sel.history] == [True, False, True, False, False]
    assert "2 successive candidates" in sel.stop
    assert candidates(4) == ["elliptical", "hermite3", "hermite4"]
    with pytest.raises(Exception, match="order cap"):
        candidates(9)


# -- MAP + Laplace on simulated transits ------------------------------------------------------
def _laplace(tod, kind):
    """(model, MAP fit, Laplace posterior) of one beam model."""
    from helpers import map_fit

    from beaminfer.workflow.select import laplace_posterior

    model, fit = map_fit(tod, kind)
    return model, fit, laplace_posterior(model, fit, chains=2, draws=250, seed=1)


def _laplace_sequence(tod, cap, cache=None):
    from beaminfer.workflow.select import select_sequence

    cache = {} if cache is None else cache
    runs = {}

    def posterior_of(kind):
        if kind not in cache:
            cache[kind] = _laplace(tod, kind)
        runs[kind] = cache[kind]
        return runs[kind][2]

    return select_sequence(posterior_of, cap), runs


@pytest.fixture(scope="module")
def gaussian_tod(sim_dir):
    from helpers import shared_transit

    return shared_transit(sim_dir, "gaussian")


@pytest.fixture(scope="module")
def realistic_tod(sim_dir):
    from helpers import shared_transit

    return shared_transit(sim_dir, "realistic")


@pytest.fixture(scope="module")
def realistic_fits():
    """Laplace fits of the physical-optics transit, shared by this module's tests."""
    return {}


def _outside95(idata, truth_bl2, l_top):
    """Multipoles 0..l_top where the posterior's 95 % band of B_l^2 misses ``truth_bl2``."""
    from beaminfer.products.window.compute import draw_windows
    from beaminfer.products.window.read import posterior_draws

    bl2 = draw_windows(posterior_draws(idata), truth_bl2.size - 1) ** 2
    lo, hi = np.quantile(bl2, [0.025, 0.975], axis=0)
    return np.nonzero(((truth_bl2 < lo) | (truth_bl2 > hi))[: l_top + 1])[0]


def _layout_index(model, names):
    """Positions of natural parameters in the model's parameter vector."""
    pos, k = {}, 0
    for name, shape in model.layout():
        size = int(np.prod(shape)) if shape else 1
        pos[name] = k
        k += size
    return [pos[n] for n in names]


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_gaussian_input_keeps_the_richest_equivalent_beam_and_the_extra_modes_are_zero(
    gaussian_tod, tmp_path
):
    import json

    from helpers import MODELS
    from scipy import stats

    from beaminfer.formats.posterior import write_posterior
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.workflow.select import laplace_posterior, run_selection

    runs = {}

    def sample(kind):  # what sample_products gives the sequence, with Laplace draws
        model = build_model([str(gaussian_tod)], kind)
        fit = fit_map(model, strict=False)
        runs[kind] = (model, fit)
        path = tmp_path / f"posterior_{kind}.nc"
        write_posterior(laplace_posterior(model, fit, draws=250, seed=1), path, force=True)
        return {"posterior": path}

    rec = run_selection(sample, tmp_path, stem=lambda kind: kind, cap=4)
    assert rec["fitted"] == ["elliptical", "hermite3", "hermite4"]  # two idle orders: stop
    saved = json.loads((tmp_path / "compare.json").read_text())
    assert saved["sequence"]["stop"] == rec["stop"]
    assert {p.name for p in rec["paths"]} >= {"compare.csv", "compare.json"}
    # the richest LOO-equivalent model is kept; it reports the elliptical's window and flux;
    # the run's window is made from every LOO-equivalent model, and each of them covers the
    # input beam's B_l^2 (its closed form) up to B_l^2 = 1e-3
    from beaminfer.beams.scenario import scenario_beam
    from beaminfer.config.scenario import load
    from beaminfer.formats.posterior import read_posterior
    from beaminfer.products.window.compute import beam_window

    agree = saved["agreement"]
    assert agree["reference"] in ("hermite3", "hermite4")
    assert rec["selected"] == saved["selected"] == agree["reference"]
    assert rec["order"] == int(agree["reference"][-1])
    assert agree["models"]["elliptical"]["agrees"]
    assert sorted(rec["candidates"]) == sorted(agree["loo_equivalent"])
    assert "elliptical" in rec["candidates"] and agree["reference"] in rec["candidates"]
    truth = beam_window(scenario_beam(load(MODELS / "paper_jupiter1_elliptical.toml")), 800) ** 2
    l_floor = int(np.argmax(truth <= 1e-3))
    for kind in rec["candidates"]:
        idata = read_posterior(tmp_path / f"posterior_{kind}.nc")
        assert _outside95(idata, truth, l_floor).size == 0, kind
    rows = {m["name"]: m for m in saved["models"]}
    for kind in ("hermite3", "hermite4"):  # not preferred: within 2 dse of the elliptical
        diff = rows["elliptical"]["elpd_loo"] - rows[kind]["elpd_loo"]
        dse = max(rows[kind]["dse"], rows["elliptical"]["dse"])
        assert diff > -2.0 * dse
        assert len(saved["pareto_k"][kind]) == rows[kind]["n_rings"]
    model, fit = runs["hermite4"]
    names = [n for n in model.beam_names if n.startswith("a")]
    assert len(names) == 9
    idx = _layout_index(model, names)
    a = np.asarray(fit["_vec"])[idx]
    cov = np.asarray(fit["_cov"])[np.ix_(idx, idx)]
    assert np.all(np.abs(a) < 3.5 * np.sqrt(np.diag(cov)))
    # jointly: a^T C^-1 a is chi2 with 9 dof under "all zero"
    assert float(a @ np.linalg.solve(cov, a)) < stats.chi2.ppf(0.999, len(names))


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_physical_optics_selection_keeps_a_model_whose_window_covers_the_grid(
    realistic_tod, realistic_fits
):
    """hermite6 and hermite7 are as good as hermite8 by LOO (within 2 dse), so the
    fewest-parameters rule would keep hermite6 or hermite7; their windows miss the grid
    beam's own B_l^2 at low l (too little power in the wings). The rule keeps the richest
    LOO-equivalent model, whose 95 % band covers the grid's B_l^2 (ducc0 transform of the
    grid, about its centroid) at every l <= 600, and so does the envelope of the
    LOO-equivalent models' bands (the run's window)."""
    from helpers import MODELS

    from beaminfer.config.scenario import load
    from beaminfer.instrument.realistic import load_grid_beam
    from beaminfer.products.compare import compare_posteriors
    from beaminfer.products.window.compute import draw_windows, grid_window
    from beaminfer.products.window.read import posterior_draws

    kinds = ("elliptical", "hermite6", "hermite7", "hermite8")
    for kind in kinds:
        if kind not in realistic_fits:
            realistic_fits[kind] = _laplace(realistic_tod, kind)
    named = [(k, realistic_fits[k][2]) for k in kinds]
    comp = compare_posteriors(named)
    t = comp.table
    equal = t[t["elpd_diff"] <= 2 * t["dse"]]
    parsimony = str(equal.sort_values("n_params").index[0])
    assert parsimony in ("hermite6", "hermite7")
    truth = grid_window(load_grid_beam(load(MODELS / "paper_realistic_alpha80.toml")), 700) ** 2
    missed = _outside95(dict(named)[parsimony], truth, 600)
    assert missed.size > 50 and missed[0] <= 10  # low l: the wings' second moment
    assert comp.selected == str(equal.sort_values("n_params").index[-1]) == "hermite8"
    assert not comp.agreement["models"][parsimony]["agrees"]
    assert _outside95(dict(named)[comp.selected], truth, 600).size == 0
    # the run's window: the envelope of every LOO-equivalent model's 95 % band
    equiv = comp.agreement["loo_equivalent"]
    assert sorted(equiv) == sorted(str(n) for n in equal.index)
    bands = [
        np.quantile(draw_windows(posterior_draws(dict(named)[n]), 700) ** 2, [0.025, 0.975], 0)
        for n in equiv
    ]
    lo, hi = np.min([b[0] for b in bands], 0), np.max([b[1] for b in bands], 0)
    assert not np.any(((truth < lo) | (truth > hi))[:601])


@pytest.mark.slow  # seven MAP fits (one per order), about 80 s on 2 shared cores
def test_physical_optics_beam_chosen_model_fits_and_recovers_beam_and_tb(
    realistic_tod, realistic_fits
):
    from helpers import MODELS

    from beaminfer.beams.scenario import scenario_beam
    from beaminfer.config.scenario import load
    from beaminfer.infer.ppc import ppc
    from beaminfer.products.budget import tb_budget
    from beaminfer.products.budget.draws import laplace_draws
    from beaminfer.workflow.beam_check import beam_record
    from beaminfer.workflow.select import pair_dse

    sel, runs = _laplace_sequence(realistic_tod, cap=8, cache=realistic_fits)
    chosen = sel.selected
    model, fit, idata = runs[chosen]
    assert registry.order_of(chosen) >= 4
    assert abs(fit["chi2_dof"] - 1.0) < 0.03
    assert runs["elliptical"][1]["chi2_dof"] > 1.3
    t = sel.comparison.table
    named = [(k, r[2]) for k, r in runs.items()]
    gain = t.loc[chosen, "elpd_loo"] - t.loc["elliptical", "elpd_loo"]
    assert gain > 4.0 * pair_dse(named, chosen, "elliptical")
    p = ppc(model, idata.posterior, n=100, seed=2)["p_value"]
    assert 0.05 < p < 0.95
    # the beam against the grid the simulator used: its own sum of power / z (independent)
    grid = scenario_beam(load(MODELS / "paper_realistic_alpha80.toml"))
    rec = beam_record(idata.posterior, grid)
    assert rec["input"]["omega_sphere_sr"] == pytest.approx(grid.omega_sky_sr(), rel=1e-12)
    assert abs(rec["omega_sphere_rel_diff"]) < 0.002
    assert rec["max_abs_difference_in_contour"] < 0.01
    # the elliptical Gaussian misses the wings: its solid angle is 0.7 % short (docs/beams.md)
    rec_g = beam_record(runs["elliptical"][2].posterior, grid)
    assert rec_g["omega_sphere_rel_diff"] < -0.005
    assert rec_g["max_abs_difference_in_contour"] > 0.01
    # T_b within 0.3 % of the input, and the budget's interval covers it
    target = tb_budget([laplace_draws(model, fit, n_draws=2000, seed=3)])["targets"][0]
    truth = target["truth_t_b_k"]
    assert abs(target["t_b_k"]["central"] / truth - 1.0) < 0.003
    lo, hi = target["t_b_k"]["ci68"]
    assert lo < truth < hi


# -- beaminfer validate with a hermite model: the beam shape fixed at its pseudo-truth ---------
def test_validate_accepts_hermite_models_and_ranks_the_gaussian_part():
    from beaminfer.errors import BeamInferError
    from beaminfer.infer.params import GAUSSIAN_NAMES
    from beaminfer.products.calibration.config import EnsembleConfig, param_names

    assert param_names("hermite6") == (*GAUSSIAN_NAMES, "log_r_k")
    assert EnsembleConfig("x = 1", model="hermite6").model == "hermite6"
    with pytest.raises(BeamInferError, match="hermite3"):
        EnsembleConfig("x = 1", model="hermite9")


def test_hermite_ensemble_truth_on_a_gaussian_beam_is_that_beam_moved_by_the_prior_draw():
    from helpers import MODELS

    from beaminfer.infer.params import natural
    from beaminfer.products.calibration.config import EnsembleConfig
    from beaminfer.workflow.validate.hermite_truth import reference
    from beaminfer.workflow.validate.simulation import SimulationRunner

    text = (MODELS / "paper_jupiter1_elliptical.toml").read_text()
    runner = SimulationRunner(EnsembleConfig(text, model="hermite4", draws=50, n_ranks=20))
    sc = runner.scene.scenario
    b = sc.beam
    ref, ln_c = reference(runner)
    # the noiseless fit of a model that contains the beam is the beam itself
    want = natural(
        {
            "sigma_arcmin": b.sigma_arcmin,
            "r": b.r,
            "eps_deg": b.eps_deg,
            "x_star": b.x_star,
            "y_star": b.y_star,
        },
        b.x_star,
        b.y_star,
    )
    for k, v in want.items():
        assert ref[k] == pytest.approx(v, abs=2e-4)
    assert max(abs(ref[k]) for k in shapelets.coefficient_names(4)) < 1e-4
    assert abs(ln_c) < 1e-4
    truth, td, _ = runner.simulate(3)
    # the shape and amplitude are the beam's; the centre moved (sbc: pointing varies)
    for k in ("log_sigma", "g1", "g2"):
        assert truth[k] == pytest.approx(ref[k], abs=2e-4)
    assert abs(truth["dx_arcmin"] - ref["dx_arcmin"]) > 1e-2
    assert truth["log_r_k"] == pytest.approx(math.log(td.attrs["true_r_k_mk"]), abs=2e-4)


def test_run_settings_and_command_line_take_auto_and_hermite_models():
    from beaminfer.cli import build_parser
    from beaminfer.errors import BeamInferError
    from beaminfer.workflow.settings import RunSettings

    assert RunSettings(model="auto", order_cap=5).order_cap == 5
    assert RunSettings(model="hermite4").stem == "hermite4"
    with pytest.raises(BeamInferError, match="order_cap"):
        RunSettings(model="auto", order_cap=9)
    args = build_parser().parse_args(["run", "--out", "x", "--model", "auto", "--order-cap", "6"])
    assert (args.model, args.order_cap) == ("auto", 6)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--out", "x", "--model", "hermite9"])


def test_report_section_shows_model_order_loo_table_and_beam_difference(tmp_path):
    import json

    from beaminfer.report.beam_model import beam_model_section

    assert "no beam_model.json" in beam_model_section(tmp_path)[0]
    u = np.linspace(-40, 40, 21)
    diff = 0.004 * np.outer(np.sin(u / 10), np.cos(u / 13))
    rec = {
        "model": "hermite6",
        "order": 6,
        "omega_sphere_sr": 1.0488e-4,
        "omega_plane_sr": 1.0444e-4,
        "input": {"omega_sphere_sr": 1.0494e-4, "omega_plane_sr": 1.0450e-4},
        "omega_sphere_rel_diff": -6.3e-4,
        "match_level_db": -20.0,
        "max_abs_difference_in_contour": 0.0054,
        "u_arcmin": u.tolist(),
        "v_arcmin": u.tolist(),
        "difference": diff.tolist(),
        "input_db": (-3.0 * (u[:, None] ** 2 + u[None, :] ** 2) / 200).tolist(),
    }
    models = [
        {
            "name": n,
            "rank": k,
            "elpd_loo": e,
            "se": 44.0,
            "elpd_diff": d,
            "dse": s,
            "weight": 0.3,
            "p_loo": 20.0,
            "max_pareto_k": kmax,
            "n_pareto_k_bad": bad,
            "n_params": p,
            "warning": False,
        }
        for k, (n, e, d, s, kmax, bad, p) in enumerate(
            [
                ("hermite6", 1715.7, 0.0, 0.0, 0.69, 0, 27),
                ("elliptical", -65.1, 1780.8, 262.4, 1.04, 8, 5),
            ]
        )
    ]
    seq = {"fitted": ["elliptical", "hermite6"], "stop": "reached the order cap (6)"}
    (tmp_path / "beam_model.json").write_text(json.dumps(rec))
    differs = {"agrees": False, "bl2_outside_ranges": [[1, 241]], "flux_outside": False}
    agreement = {"reference": "hermite8", "models": {"hermite6": differs}}
    (tmp_path / "compare.json").write_text(
        json.dumps({"models": models, "rule": "the rule", "sequence": seq, "agreement": agreement})
    )
    html_text, figs = beam_model_section(tmp_path, "hermite6")
    assert '<tr class="good"><td class="name">hermite6</td>' in html_text
    assert "elliptical" in html_text and "reached the order cap (6)" in html_text
    assert 'data-value="1.04"' in html_text  # the elliptical's max Pareto k
    assert "0.0054" in html_text and figs["beam_difference"][:4] == b"\x89PNG"
    assert "hermite6 vs hermite8" in html_text and "at l = 1-241" in html_text
