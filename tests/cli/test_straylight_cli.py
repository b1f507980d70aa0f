"""The ``beaminfer straylight`` command, its library entry point and its ``[straylight]`` table."""

import argparse
import json

import healpy as hp
import numpy as np
import pytest
from astropy.io import fits

from beaminfer.cli import straylight as cli_straylight
from beaminfer.errors import OutputExistsError, ScenarioError
from beaminfer.formats.grasp import write_cut_file
from beaminfer.studies.straylight.config import load_straylight, parse_straylight
from beaminfer.studies.straylight.grasp_cut import CutPattern, polar_cuts_from_gain
from beaminfer.studies.straylight.pattern import ParametricPattern
from beaminfer.studies.straylight.run import run_straylight

SCENARIO = """\
[instrument]  # other tables belong to the main scenario loader and are ignored here
name = "LFI-30"

[straylight]
duration_days = 4.0
ring_hours = 12.0
sample_arcmin = 60.0
precession = false
bodies = ["sun", "earth", "moon"]
n_workers = 1

[straylight.temperatures_k]
moon = 230.0

[straylight.pattern]
antispill_level_db = -95.0

[[straylight.pattern.lobes]]
theta_deg = 95.0
phi_deg = 0.0
level_db = -65.0
width_deg = 8.0
"""


def _main(argv):
    parser = argparse.ArgumentParser(prog="beaminfer")
    sub = parser.add_subparsers()
    cli_straylight.add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_command_writes_maps_plots_and_summary(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    out = tmp_path / "out"
    assert _main(["straylight", str(scen), "--nside", "16", "--out", str(out)]) == 0
    assert "straylight (simple): max" in capsys.readouterr().out
    for name in ("sun", "earth", "moon", "total"):
        assert (out / f"straylight_{name}.fits").exists()
        assert (out / f"straylight_{name}.png").stat().st_size > 1000
    hdr = fits.getheader(out / "straylight_total.fits", 1)
    assert (hdr["COORDSYS"], hdr["ORDERING"], hdr["NSIDE"], hdr["TUNIT1"]) == ("E", "RING", 16, "K")
    maps = {n: hp.read_map(out / f"straylight_{n}.fits") for n in ("sun", "earth", "moon", "total")}
    hits = hp.read_map(out / "hits.fits", dtype=np.int64)
    seen = hits > 0
    np.testing.assert_allclose(
        maps["total"][seen], (maps["sun"] + maps["earth"] + maps["moon"])[seen], rtol=1e-12
    )
    assert np.all(maps["total"][~seen] == hp.UNSEEN)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["text"] == SCENARIO
    assert summary["scan"]["strategy"] == "simple" and summary["scan"]["n_rings"] == 8
    assert hits.sum() == summary["results"]["n_samples"] == 8 * summary["scan"]["samples_per_ring"]
    tot = summary["results"]["maps"]["total"]
    assert tot["max_uk"] == pytest.approx(maps["total"][seen].max() * 1e6, rel=1e-12)
    assert tot["rms_uk"] == pytest.approx(np.sqrt(np.mean(maps["total"][seen] ** 2)) * 1e6)
    assert summary["bodies"][2] == {"name": "moon", "radius_km": 1737.4, "temperature_k": 230.0}
    assert summary["pattern"]["antispill_level_db"] == -95.0
    assert (
        abs(
            summary["pattern"]["integral_4pi_healpix_sr"] / summary["pattern"]["integral_4pi_sr"]
            - 1
        )
        < 1e-3
    )
    assert summary["performance"]["peak_rss_mb"] > 0

    with pytest.raises(OutputExistsError, match="straylight_sun.fits"):
        _main(["straylight", str(scen), "--nside", "16", "--out", str(out)])
    assert (
        _main(
            ["straylight", str(scen), "--nside", "16", "--out", str(out), "--force", "--precession"]
        )
        == 0
    )
    assert json.loads((out / "summary.json").read_text())["scan"]["precession_deg"] == 10.0


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"duration_dayz": 1.0}, r"unknown key straylight\.duration_dayz"),
        ({"pattern": {"floor_db": -90.0}}, r"unknown key straylight\.pattern\.floor_db"),
        (
            {"pattern": {"lobes": [{"theta_deg": 90.0}]}},
            r"lobes\[0\] lacks level_db, phi_deg, width_deg",
        ),
        (
            {
                "pattern": {
                    "lobes": [
                        {
                            "theta_deg": 90.0,
                            "phi_deg": 0.0,
                            "level_db": -60.0,
                            "width_deg": 5.0,
                            "x": 1,
                        }
                    ]
                }
            },
            r"unknown key straylight\.pattern\.lobes\[0\]\.x",
        ),
        ({"temperatures_k": {"mars": 200.0}}, r"unknown key straylight\.temperatures_k\.mars"),
        ({"alpha_deg": "80"}, r"straylight\.alpha_deg: expected a number, got '80'"),
        ({"nside": 64.0}, r"straylight\.nside: expected an integer, got 64\.0"),
        ({"temperatures_k": {"sun": "hot"}}, r"straylight\.temperatures_k\.sun: expected a number"),
        ({"pattern": {"lobes": {"theta_deg": 1.0}}}, r"pattern\.lobes: expected a list"),
        ({"nside": 100}, r"nside = 100 must be a power of 2"),
        ({"bodies": ["sun", "jupiter"]}, r"unknown body 'jupiter'"),
        ({"pattern": {"kind": "grasp"}}, r"needs straylight\.pattern\.file"),
        (
            {"pattern": {"kind": "grasp", "file": "x.cut", "fwhm_arcmin": 30.0}},
            r"fwhm_arcmin is a parametric key",
        ),
        ({"pattern": {"kind": "ticra"}}, r"choose 'parametric' or 'grasp'"),
        ({"beam_center": [0.1]}, r"beam_center"),
        ({"start": "yesterday"}, r"straylight\.start='yesterday' is not a date"),
    ],
)
def test_bad_tables_name_the_key(table, match):
    with pytest.raises(ScenarioError, match=match):
        cfg = parse_straylight(table)
        cfg.scan.ring_times()


def test_defaults_and_overrides(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("[other]\nx = 1\n")
    cfg, text = load_straylight(path, nside=64)
    assert cfg.nside == 64 and cfg.scan.precession_deg == 0.0 and cfg.scan.alpha_deg == 80.0
    assert cfg.pattern == ParametricPattern()
    assert [b.temperature_k for b in cfg.bodies] == [6000.0, 300.0, 250.0]
    cfg = parse_straylight({"precession": True, "pattern": {"near_level_db": False}})
    assert cfg.scan.precession_deg == 10.0 and cfg.pattern.near_level_db is None
    cfg = parse_straylight({"precession": True, "precession_deg": 7.5}, precession=False)
    assert cfg.scan.precession_deg == 0.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[straylight\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_straylight(bad)


def test_grasp_pattern_from_the_scenario(tmp_path):
    ref = ParametricPattern()
    write_cut_file(tmp_path / "beam.cut", polar_cuts_from_gain(ref.gain, [0.0, 60.0, 120.0], 1.0))
    cfg = parse_straylight({"pattern": {"kind": "grasp", "file": "beam.cut"}}, base=tmp_path)
    assert isinstance(cfg.pattern, CutPattern)
    assert cfg.pattern_description == {"kind": "grasp", "file": str(tmp_path / "beam.cut")}


def test_library_entry_point_without_argparse(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO.replace('bodies = ["sun", "earth", "moon"]', 'bodies = ["moon"]'))
    out = tmp_path / "lib"
    products = run_straylight(scen, out, nside=8, progress=False)
    assert sorted(p.name for p in products.paths) == sorted(q.name for q in out.iterdir())
    assert {p.name for p in products.paths} == {
        "straylight_moon.fits",
        "straylight_total.fits",
        "straylight_moon.png",
        "straylight_total.png",
        "hits.fits",
        "hits.png",
        "summary.json",
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary["results"] == products.summary["results"] and products.strategy == "simple"
    assert [b["name"] for b in summary["bodies"]] == ["moon"]
    moon = hp.read_map(out / "straylight_moon.fits")
    total = hp.read_map(out / "straylight_total.fits")
    np.testing.assert_array_equal(moon, total)
    assert fits.getheader(out / "hits.fits", 1)["NSIDE"] == 8
    with pytest.raises(OutputExistsError):
        run_straylight(scen, out, nside=8, progress=False)


def test_messages_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[straylight]\nnside = 64.0\n")
    with pytest.raises(ScenarioError, match=f"{bad}: straylight.nside: expected an integer"):
        load_straylight(bad)
    bad.write_text("[straylight.pattern]\nfloor = 1.0\n")
    with pytest.raises(ScenarioError, match=f"unknown key straylight.pattern.floor in {bad}"):
        load_straylight(bad)
