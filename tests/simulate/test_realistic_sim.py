"""Grid beams in the simulator and the paper's Table 2 "Alcatel case1" fits (Sect. 3.2)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import xarray as xr
from helpers import MODELS, simulate_one

from beaminfer.config.scenario import load, loads
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import ScenarioError

SCENARIO = MODELS / "paper_realistic_alpha80.toml"


@pytest.fixture(scope="module")
def realistic_tod(sim_dir):
    # shared with tests/products/test_shape.py through the session's sim_dir
    path = sim_dir / "realistic_alpha80" / "jupiter_1.nc"
    if not path.exists():
        simulate_one(SCENARIO, path.parent)
    return path


@pytest.fixture(scope="module")
def fits(realistic_tod):
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel

    return {
        k: fit_map(BeamModel(k, load_transits([realistic_tod]))) for k in ("circular", "elliptical")
    }


def _value(fit, name):
    v = fit["params"][name]["value"]
    return v[0] if isinstance(v, list) else v


def test_scenario_is_the_papers_setup():
    sc = load(SCENARIO)
    assert sc.scanning.alpha_deg == 80.0 and sc.scanning.sample_step_arcmin == 11.0
    assert sc.scanning.pointing_period_h == 1.0 and sc.beam.kind == "grid"
    # antisolar law: the spin axis follows the Sun, 360 deg / year every hour ~ 2.46'/h
    step = 360.0 * 60.0 / (365.25 * 24.0) * sc.scanning.pointing_period_h
    assert 2.4 < step < 2.5


def test_table2_ordering(fits):
    c, e = fits["circular"], fits["elliptical"]
    # the paper: 8.094 (circular) >> 1.232 (elliptical) > 1
    assert c["chi2_dof"] > 2.0 * e["chi2_dof"]
    assert e["chi2_dof"] > 1.0 + 5.0 * math.sqrt(2.0 / e["dof"])
    assert e["chi2_dof"] < 2.0


def test_elliptical_fit_matches_the_beam_itself(fits, realistic_tod):
    """The MAP fit of the TOD and a least-squares fit of the grid (independent) agree."""
    from beaminfer.instrument.grid_beam import second_moments
    from beaminfer.instrument.realistic import load_grid_beam

    e = fits["elliptical"]
    attrs = xr.open_dataset(realistic_tod, engine="h5netcdf").attrs
    beam = load_grid_beam(load(SCENARIO))
    mom = second_moments(beam, -20.0)
    assert abs(_value(e, "r") / mom.ellipticity - 1) < 0.03
    assert abs(_value(e, "eps_deg") - math.degrees(mom.angle_rad)) < 2.0
    assert abs(_value(e, "sigma_arcmin") / (mom.sigma_rad / RAD_PER_ARCMIN) - 1) < 0.03
    assert abs(_value(e, "r") - attrs["grid_fit_r"]) < 0.03
    # the fitted centroid is the beam's, within an arcmin (the peak is 3' off by coma)
    for k in ("x_star", "y_star"):
        assert abs(_value(e, k) - attrs[f"grid_fit_{k}"]) < 1.0 * RAD_PER_ARCMIN
    # ... and the scenario puts it at the paper's Table 2 centroid
    assert abs(_value(e, "x_star") - (-5.5756e-2)) < 1.0 * RAD_PER_ARCMIN
    assert abs(_value(e, "y_star") - 7.3001e-2) < 1.0 * RAD_PER_ARCMIN


def test_tod_attrs_describe_the_grid_beam(realistic_tod):
    from beaminfer.instrument.realistic import load_grid_beam

    a = xr.open_dataset(realistic_tod, engine="h5netcdf").attrs
    beam = load_grid_beam(load(SCENARIO))
    assert a["beam_kind"] == "grid" and a["grid_model"] == "physical_optics"
    assert a["grid_source"].endswith("realistic_30ghz.toml") and len(a["grid_sha256"]) == 64
    assert a["omega_main_plane_sr"] == pytest.approx(beam.power.sum() * beam.du_rad * beam.dv_rad)
    assert 0.95 < a["grid_main_beam_fraction"] < 1.0
    assert a["grid_fit_fwhm_arcmin"] == pytest.approx(
        2 * math.sqrt(2 * math.log(2)) * a["grid_fit_sigma_arcmin"]
    )
    assert "true_sigma_arcmin" not in a  # no Gaussian truth for a grid beam


def _gaussian_scenario(grid_file=None):
    sc = load(MODELS / "paper_jupiter1_elliptical.toml")
    text = sc.text
    if grid_file is not None:
        text = text.replace('kind = "gaussian"', f'kind = "grid"\ngrid_file = "{grid_file}"')
    return text


def test_grasp_gaussian_grid_simulates_like_eq1(tmp_path):
    """A GRASP file of Eq. 1 gives the same TOD as the analytic Gaussian beam."""
    from beaminfer.instrument.grid_beam import GridBeam
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import simulate_transit
    from beaminfer.simulate.transits import find_transits

    sc_g = loads(_gaussian_scenario(), str(tmp_path / "g.toml"))
    b = sc_g.beam
    sp = b.sigma_arcmin * math.sqrt(b.r) * RAD_PER_ARCMIN
    sm = b.sigma_arcmin / math.sqrt(b.r) * RAD_PER_ARCMIN
    # header centre deliberately wrong: the scenario's x*, y* must win
    GridBeam.elliptical_gaussian(
        sp, sm, math.radians(b.eps_deg), x_star=0.0, y_star=0.0, step_sigma=0.05
    ).to_grasp(tmp_path / "beams" / "gauss.grd")
    scen = tmp_path / "grid.toml"
    scen.write_text(_gaussian_scenario("beams/gauss.grd"))
    sc = load(scen)
    sc = dataclasses.replace(
        sc, scanning=dataclasses.replace(sc.scanning, patch_half_width_deg=1.5)
    )
    sc_g = dataclasses.replace(sc_g, scanning=sc.scanning)
    geom = build_geometry(sc)
    rings = find_transits(geom, "jupiter", b.x_star, math.radians(1.5))[0]
    ds_grid = simulate_transit(sc, geom, "jupiter", 1, rings, 1)
    ds_gau = simulate_transit(sc_g, geom, "jupiter", 1, rings, 1)
    assert ds_grid.sizes["sample"] == ds_gau.sizes["sample"] > 500
    np.testing.assert_allclose(ds_grid.x_t, ds_gau.x_t, rtol=0, atol=0)
    peak = float(ds_gau.signal_mk.max())
    np.testing.assert_allclose(ds_grid.signal_mk, ds_gau.signal_mk, rtol=0, atol=2e-4 * peak)
    assert ds_grid.attrs["omega_main_plane_sr"] == pytest.approx(2 * math.pi * sp * sm, rel=1e-6)
    assert ds_grid.attrs["grid_fit_r"] == pytest.approx(b.r, rel=1e-4)
    assert ds_grid.attrs["grid_fit_x_star"] == pytest.approx(b.x_star, abs=1e-8)


@pytest.mark.parametrize(
    ("grid_file", "content", "match"),
    [
        ("missing.toml", None, "file not found"),
        ("beam.txt", "x", r"neither a GRASP grid \(.grd\) nor"),
        ("bad.toml", "[physical_optics]\nfrequency_ghz = -1\n", "beam.grid_file"),
        ("bad.grd", "not a grasp file\n", "beam.grid_file"),
        ("notable.toml", "a = 1\n", r"missing table \[physical_optics\]"),
    ],
)
def test_bad_grid_file_is_a_scenario_error(tmp_path, grid_file, content, match):
    from beaminfer.beams.scenario import scenario_beam

    if content is not None:
        (tmp_path / grid_file).write_text(content)
    scen = tmp_path / "s.toml"
    scen.write_text(_gaussian_scenario(grid_file))
    with pytest.raises(ScenarioError, match=match):
        scenario_beam(load(scen))
