"""Relative paths in a scenario resolve against its own folder wherever its text travels.

A scenario's text is copied into the run folder, into every TOD's attributes and into a
validation ensemble's configuration, whose workers parse it as ``"<ensemble scenario>"``
from their own working directory. ``config.paths.anchor_paths`` makes the paths in that
text absolute when the file is read.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from beaminfer.config.paths import PATH_KEYS, anchor_paths
from beaminfer.config.scenario import load, loads
from beaminfer.errors import ScenarioError
from beaminfer.instrument.realistic import resolve_grid_file
from beaminfer.products.calibration.config import EnsembleConfig
from beaminfer.studies.cmb.config import parse_cmb

MODELS = Path(__file__).resolve().parents[2] / "models"

GRID_SCENARIO = """\
name = "grid_rel"
# grid_file = "beams/b.grd" in a comment stays as written
[beam]
kind = "grid"
grid_file = "beams/b.grd"   # relative to this file's folder
"""


def _scenario_dir(tmp_path, text=GRID_SCENARIO, folder="scen"):
    base = tmp_path / folder
    (base / "beams").mkdir(parents=True)
    (base / "beams" / "b.grd").write_text("placeholder\n")
    (base / "beams" / "b.toml").write_text("placeholder\n")
    (base / "cl.txt").write_text("0 0\n")
    (base / "s.toml").write_text(text, encoding="utf-8")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    return base, elsewhere


def test_ensemble_text_names_the_scenario_folders_grid_from_another_cwd(tmp_path, monkeypatch):
    """validate's workers parse the text alone, from another working directory."""
    base, elsewhere = _scenario_dir(tmp_path)
    sc = load(base / "s.toml")
    cfg = EnsembleConfig(scenario_toml=sc.text, mode="sbc", n_sims=1)
    monkeypatch.chdir(elsewhere)
    worker_sc = loads(cfg.scenario_toml, "<ensemble scenario>")  # as build_scene does
    assert resolve_grid_file(worker_sc) == (base / "beams" / "b.grd").resolve()
    assert Path(worker_sc.beam.grid_file).is_absolute()


def test_run_folder_copy_names_the_same_grid(tmp_path, monkeypatch):
    """run writes sc.text into its folder and reads that copy back (priors, PPC)."""
    base, elsewhere = _scenario_dir(tmp_path)
    monkeypatch.chdir(elsewhere)
    sc = load(Path("..") / "scen" / "s.toml")  # a relative scenario path
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "scenario.toml").write_text(sc.text, encoding="utf-8")
    copy = load(run_dir / "scenario.toml")
    assert resolve_grid_file(copy) == (base / "beams" / "b.grd").resolve()
    assert copy.text == sc.text  # anchoring an anchored text changes nothing


def test_text_keeps_its_comments_and_layout(tmp_path):
    base, _ = _scenario_dir(tmp_path)
    text = load(base / "s.toml").text
    lines = text.splitlines()
    assert lines[1] == GRID_SCENARIO.splitlines()[1]  # the comment line is untouched
    want = str((base / "beams" / "b.grd").resolve())
    assert lines[4] == f'grid_file = "{want}"   # relative to this file\'s folder'
    assert len(lines) == len(GRID_SCENARIO.splitlines())


def test_every_path_key_is_anchored_and_builtin_is_not(tmp_path, monkeypatch):
    text = (
        GRID_SCENARIO
        + '[mission]\nephemeris = "de430.bsp"\nspacecraft_ephemeris = "orbit/sc.csv"\n'
        + "planet_table = 'orbit/jupiter.csv'\n"
        + '[cmb]\ncl_file = "cl.txt"\n[cmb.realistic]\nkind = "physical_optics"\n'
        + "grid_file = 'beams/b.toml'\n"
        + '[straylight.pattern]\nkind = "grasp"\nfile = "cuts/x.cut"\n'
    )
    base, elsewhere = _scenario_dir(tmp_path, text)
    out = tomllib.loads(anchor_paths(text, base))
    assert out["mission"]["ephemeris"] == str(base / "de430.bsp")
    assert out["mission"]["spacecraft_ephemeris"] == str(base / "orbit" / "sc.csv")
    assert out["mission"]["planet_table"] == str(base / "orbit" / "jupiter.csv")
    assert out["cmb"]["cl_file"] == str(base / "cl.txt")
    assert out["cmb"]["realistic"]["grid_file"] == str(base / "beams" / "b.toml")
    assert out["straylight"]["pattern"]["file"] == str(base / "cuts" / "x.cut")
    # the [cmb] reader, given the travelled text and another base, finds the same files
    monkeypatch.chdir(elsewhere)
    cfg = parse_cmb(out["cmb"], base=elsewhere)
    assert cfg.cl_file == str(base / "cl.txt")
    assert cfg.realistic.grid_file == str(base / "beams" / "b.toml")
    builtin = GRID_SCENARIO + '[mission]\nephemeris = "builtin"\n'
    assert tomllib.loads(anchor_paths(builtin, base))["mission"]["ephemeris"] == "builtin"
    named = GRID_SCENARIO + '[mission]\nephemeris = "de421"\n'  # a DE name, not a file
    assert tomllib.loads(anchor_paths(named, base))["mission"]["ephemeris"] == "de421"
    assert {k.split(".")[-1] for k in PATH_KEYS} == {
        "grid_file",
        "ephemeris",
        "spacecraft_ephemeris",
        "planet_table",
        "cl_file",
        "file",
    }


@pytest.mark.parametrize(
    "text",
    [
        'beam = {kind = "grid", grid_file = "beams/b.grd"}\n',
        'beam.kind = "grid"\nbeam.grid_file = "beams/b.grd"\n',
        "[beam]\nkind = 'grid'\ngrid_file = 'beams/b.grd'\n",
    ],
    ids=["inline-table", "dotted-key", "literal-string"],
)
def test_other_toml_spellings_are_anchored(tmp_path, text):
    base, _ = _scenario_dir(tmp_path, text)
    sc = load(base / "s.toml")
    assert sc.beam.grid_file == str((base / "beams" / "b.grd").resolve())
    assert resolve_grid_file(loads(sc.text, "<copy>")).is_file()


def test_folder_names_with_quotes_and_accents_survive(tmp_path, monkeypatch):
    base, elsewhere = _scenario_dir(tmp_path, folder='a "q" \\ é')
    sc = load(base / "s.toml")
    monkeypatch.chdir(elsewhere)
    assert resolve_grid_file(loads(sc.text, "<copy>")) == (base / "beams" / "b.grd").resolve()


def test_absolute_paths_and_pathless_scenarios_are_left_as_written(tmp_path):
    grid = tmp_path / "b.grd"
    grid.write_text("placeholder\n")
    text = f'[beam]\nkind = "grid"\ngrid_file = "{grid}"\n'
    assert anchor_paths(text, tmp_path / "other") == text
    for path in MODELS.glob("*.toml"):  # their hashes (run folders, ensembles) unchanged
        raw = path.read_text(encoding="utf-8")
        if "grid_file" not in raw and "cl_file" not in raw:
            assert load(path).text == raw, path.name


def test_a_multiline_path_string_is_a_one_line_error(tmp_path):
    text = '[beam]\nkind = "grid"\ngrid_file = """beams/b.grd"""\n'
    base, _ = _scenario_dir(tmp_path, text)
    with pytest.raises(ScenarioError, match=r"beam\.grid_file = 'beams/b\.grd': write"):
        load(base / "s.toml")


def test_the_paper_grid_scenario_resolves_from_the_repository_root(monkeypatch):
    """The case that failed: validate run from the repository root, not models/."""
    monkeypatch.chdir(MODELS.parent)
    sc = load("models/paper_realistic_alpha80.toml")
    monkeypatch.chdir(MODELS.parent / "tests")
    found = resolve_grid_file(loads(sc.text, "<ensemble scenario>"))
    assert found == MODELS / "beams" / "realistic_30ghz.toml"


def test_an_ensembles_scene_loads_the_grid_beam_from_another_cwd(tmp_path, monkeypatch):
    """What validate's worker does first: build the scene from the text, load the grid."""
    from beaminfer.instrument.realistic import load_grid_beam
    from beaminfer.workflow.validate.simulation import build_scene

    monkeypatch.chdir(MODELS.parent)
    text = load("models/paper_realistic_alpha80.toml").text
    monkeypatch.chdir(tmp_path)
    scene = build_scene(EnsembleConfig(scenario_toml=text, mode="sbc", n_sims=1))
    beam = load_grid_beam(scene.scenario)
    assert beam.meta["source"] == str(MODELS / "beams" / "realistic_30ghz.toml")
