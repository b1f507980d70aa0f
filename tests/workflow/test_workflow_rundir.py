"""The run directory's resume decisions, without a subprocess or a simulation."""

from __future__ import annotations

import json

import pytest

from beaminfer.errors import BeamInferError, OutputExistsError
from beaminfer.formats.products import MANIFEST
from beaminfer.workflow.interrupt import Interrupt
from beaminfer.workflow.rundir import RunDir


def _done(rd, step, params, inputs, name, text):
    out = rd.path / name
    out.write_text(text)
    rd.record(step, params, inputs, [out], 0.1)
    return out


@pytest.fixture
def two_steps(tmp_path):
    """A run directory with steps a (no input) and b (reads a's output) recorded."""
    rd = RunDir(tmp_path / "run", force=False)
    a = _done(rd, "a", {"x": 1}, [], "a.txt", "A")
    _done(rd, "b", {"y": 2}, [a], "b.txt", "B")
    return rd.path, a


def test_everything_recorded_is_skipped(two_steps, capsys):
    path, a = two_steps
    rd = RunDir(path, force=False)
    assert rd.up_to_date("a", {"x": 1}, [])
    assert rd.up_to_date("b", {"y": 2}, [a])
    out = capsys.readouterr().out
    assert "resuming: a is up to date (a.txt), skipped" in out
    assert "resuming: b is up to date (b.txt), skipped" in out
    man = json.loads((path / MANIFEST).read_text())
    assert {f["path"]: f["step"] for f in man["files"]} == {"a.txt": "a", "b.txt": "b"}


@pytest.mark.parametrize(
    "change,why",
    [
        ("params", "its settings changed"),
        ("output", "a.txt is missing or changed"),
        ("missing", "a.txt is missing or changed"),
    ],
)
def test_a_changed_step_is_redone_and_so_is_every_later_one(two_steps, capsys, change, why):
    path, a = two_steps
    params = {"x": 1}
    if change == "params":
        params = {"x": 2}
    elif change == "output":
        a.write_text("tampered")
    else:
        a.unlink()
    rd = RunDir(path, force=False)
    assert not rd.up_to_date("a", params, [])
    assert f"restarting from a: {why}" in capsys.readouterr().out
    assert not rd.up_to_date("b", {"y": 2}, [])  # later steps are redone unconditionally


def test_changed_input_and_missing_step(two_steps, capsys):
    path, a = two_steps
    a.write_text("new A")
    rd = RunDir(path, force=False)
    assert not rd.up_to_date("b", {"y": 2}, [a])
    assert "restarting from b: its inputs changed" in capsys.readouterr().out
    rd = RunDir(path, force=False)
    assert not rd.up_to_date("c", {}, [])
    assert "restarting from c: not done yet" in capsys.readouterr().out


def test_expected_output_not_recorded_redoes_the_step(two_steps, capsys):
    path, _ = two_steps
    rd = RunDir(path, force=False)
    assert not rd.up_to_date("a", {"x": 1}, [], expected=[path / "a.txt", path / "a2.txt"])
    assert "restarting from a: a2.txt is missing or changed" in capsys.readouterr().out


def test_force_redoes_everything(two_steps):
    path, _ = two_steps
    rd = RunDir(path, force=True)
    assert not rd.up_to_date("a", {"x": 1}, [])


def test_not_a_run_directory_and_bad_manifest(tmp_path):
    (tmp_path / "stray.txt").write_text("x")
    with pytest.raises(OutputExistsError, match="not a beaminfer run directory"):
        RunDir(tmp_path, force=False)
    RunDir(tmp_path, force=True)  # --force writes into it anyway
    (tmp_path / MANIFEST).write_text("{not json")
    with pytest.raises(BeamInferError, match="not a valid manifest"):
        RunDir(tmp_path, force=False)


def test_leftover_part_files_are_removed(tmp_path, capsys):
    rd = RunDir(tmp_path / "run", force=False)
    rd.write_manifest()
    (rd.path / ".x.nc.abc.part").write_text("half")
    RunDir(rd.path, force=False)
    assert not list(rd.path.glob(".*.part"))
    assert "removing a temporary file left by a killed run" in capsys.readouterr().out


def test_an_interrupted_step_is_not_recorded(tmp_path):
    interrupt = Interrupt()
    rd = RunDir(tmp_path / "run", force=False, interrupt=interrupt)
    interrupt.hit = True
    out = rd.path / "a.txt"
    out.write_text("A")
    with pytest.raises(KeyboardInterrupt):
        rd.record("a", {}, [], [out], 0.0)
    assert "a" not in rd.manifest["steps"]
