"""``beaminfer cmb-tod`` through its argparse sub-parser and its library entry point."""

import argparse
import json

import numpy as np
import pytest
import xarray as xr

from beaminfer.cli import cmb as cli_cmb
from beaminfer.errors import OutputExistsError, ScenarioError
from beaminfer.studies.cmb.config import CIRCULAR_FIT, GaussianFit, read_cmb_config
from beaminfer.studies.cmb.run import run_cmb_study

FAST = """
[planet]
name = "jupiter"   # other tables belong to other readers

[cmb]
seed = 7
lmax = 300
mmax = 4

[cmb.scan]
sample_step_arcmin = 30.0
"""


def _run(argv):
    parser = argparse.ArgumentParser()
    cli_cmb.add_parser(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture
def scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(FAST)
    return p


def test_outputs_consistent_and_complete(tmp_path, scenario):
    out = tmp_path / "out"
    assert _run(["cmb-tod", str(scenario), "--circles", "2", "--out", str(out)]) == 0
    names = sorted(q.name for q in out.iterdir())
    assert names == [
        "cmb_rms.json",
        "cmb_tod.nc",
        "fig10_elliptical_minus_realistic.png",
        "fig8_elliptical_minus_circular.png",
        "fig9_circular_minus_realistic.png",
    ]
    assert not [q for q in out.iterdir() if q.name.startswith(".")]  # no temporary leftovers
    table = json.loads((out / "cmb_rms.json").read_text())
    assert table["seed"] == 7 and table["lmax"] == 300 and table["n_circles"] == 2
    assert table["scenario_text"] == FAST and table["realistic_is_standin"] is True
    assert len(table["spectrum"]["sha256"]) == 64
    with xr.open_dataset(out / "cmb_tod.nc", engine="h5netcdf") as ds:
        d = ds["diff_elliptical_minus_circular"].values
        np.testing.assert_allclose(d, ds["tod_elliptical"].values - ds["tod_circular"].values)
        assert np.sqrt(np.mean(d**2)) == pytest.approx(table["rms_uk"]["elliptical-circular"])
        assert ds.attrs["seed"] == 7 and set(np.unique(ds["circle"].values)) == {0, 1}
    with pytest.raises(OutputExistsError):
        _run(["cmb-tod", str(scenario), "--out", str(out)])


def test_fit_file_overrides_the_gaussians(tmp_path, scenario):
    # Make the "elliptical" fit identical to the circular one: their TODs must coincide.
    fits = tmp_path / "fits.json"
    same = {"sigma_arcmin": 15.0, "x0": -5.5751e-2, "y0": 7.2991e-2}
    fits.write_text(json.dumps({"circular": same, "elliptical": {**same, "r": 1.0}}))
    out = tmp_path / "o"
    argv = ["cmb-tod", str(scenario), "--beams", "elliptical,circular", "--circles", "1"]
    assert _run([*argv, "--fits", str(fits), "--out", str(out)]) == 0
    table = json.loads((out / "cmb_rms.json").read_text())
    assert list(table["rms_uk"]) == ["elliptical-circular"]
    assert table["rms_uk"]["elliptical-circular"] < 1e-5 * table["tod_rms_uk"]


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[cmb.scan]\nalpha = 80.0\n", "unknown key cmb.scan.alpha"),
        ("[cmb]\nsed = 1\n", "unknown key cmb.sed"),
        ('[cmb]\nlmax = "big"\n', "cmb.lmax: expected an integer, got 'big'"),
        ("[cmb.scan]\nn_circles = 2.5\n", "cmb.scan.n_circles: expected an integer"),
        ('[cmb.realistic]\nkind = "grid"\n', "choose 'physical_optics'"),
        ("[cmb.circular]\nr = 1.2\n", "cmb.circular takes"),
        ("[cmb\n", "not valid TOML"),
    ],
)
def test_bad_scenarios(tmp_path, extra, match):
    p = tmp_path / "bad.toml"
    p.write_text(extra)
    with pytest.raises(ScenarioError, match=match):
        _run(["cmb-tod", str(p), "--out", str(tmp_path / "o")])


def test_bad_beams_and_fits(tmp_path, scenario):
    with pytest.raises(ScenarioError, match="beams gaussian: give distinct names among"):
        _run(["cmb-tod", str(scenario), "--beams", "gaussian", "--out", str(tmp_path)])
    fits = tmp_path / "f.json"
    fits.write_text('{"ellipse": {}}')
    with pytest.raises(ScenarioError, match="unknown entry 'ellipse'"):
        _run(["cmb-tod", str(scenario), "--fits", str(fits), "--out", str(tmp_path)])


def test_library_entry_point_without_argparse(tmp_path, scenario):
    out = tmp_path / "lib"
    products = run_cmb_study(scenario, out, beams=("elliptical", "circular"), circles=1)
    assert [p.name for p in products.paths] == [
        "cmb_tod.nc",
        "cmb_rms.json",
        "fig8_elliptical_minus_circular.png",
    ]
    assert all(p.is_file() for p in products.paths)
    table = json.loads((out / "cmb_rms.json").read_text())
    assert table["rms_uk"] == products.rms_uk
    assert table["realistic_is_standin"] is False and table["n_circles"] == 1
    assert table["scan"]["sample_step_arcmin"] == 30.0 and table["scan"]["n_circles"] == 1
    with pytest.raises(OutputExistsError):
        run_cmb_study(scenario, out, beams=("elliptical", "circular"), circles=1)
    again = run_cmb_study(scenario, out, beams=("elliptical", "circular"), circles=1, force=True)
    assert again.rms_uk == products.rms_uk


def test_config_defaults_and_paths(tmp_path, scenario):
    cfg, text = read_cmb_config(scenario)
    assert text == FAST and (cfg.seed, cfg.lmax, cfg.mmax, cfg.nthreads) == (7, 300, 4, 2)
    assert cfg.circular == CIRCULAR_FIT and cfg.elliptical == GaussianFit()
    assert cfg.scan.sample_step_arcmin == 30.0 and cfg.scan.n_circles == 3
    assert cfg.cl_file == "" and cfg.realistic_is_standin
    p = tmp_path / "po.toml"
    p.write_text(
        '[cmb]\ncl_file = "cl.txt"\n[cmb.realistic]\nkind = "physical_optics"\n'
        'grid_file = "beams/b.toml"\n'
    )
    cfg, _ = read_cmb_config(p)
    assert cfg.cl_file == str((tmp_path / "cl.txt").resolve())
    assert cfg.realistic.grid_file == str((tmp_path / "beams/b.toml").resolve())
    assert not cfg.realistic_is_standin
    p.write_text('[cmb.realistic]\nkind = "physical_optics"\n')
    with pytest.raises(ScenarioError, match="grid_file is required"):
        read_cmb_config(p)
