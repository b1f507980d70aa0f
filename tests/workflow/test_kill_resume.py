"""The kill test (issue 28): SIGINT and SIGKILL at seeded random moments of ``run``,
``sample``, ``campaign`` and ``validate``; afterwards the folder is absent, complete or
resumable, the rerun without ``--force`` succeeds, and its products equal an
uninterrupted run's (every number of the JSON products, relative 1e-10).

It runs the machinery of ``benchmarks/kill_resume.py`` (the study of 20 moments per
command recorded in docs/reliability.md) with 3 moments per command.
"""

from __future__ import annotations

import importlib.util

import pytest
from helpers import ROOT


def _study_module():
    spec = importlib.util.spec_from_file_location(
        "kill_resume", ROOT / "benchmarks" / "kill_resume.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_classification_reads_the_folder(tmp_path):
    """absent / complete / resumable / partial, from the files alone (fast)."""
    kr = _study_module()
    out = tmp_path / "s"
    assert kr.classify("sample", out) == "absent"
    out.mkdir()
    (out / ".beaminfer.lock").write_text("123\n")
    (out / ".posterior_elliptical.nc.abc.123.part").write_text("half")
    assert kr.classify("sample", out) == "absent"  # the folder's records and temporaries
    (out / "posterior_elliptical.nc").write_text("x")
    assert kr.classify("sample", out) == "partial"
    for name in kr.SAMPLE_PRODUCTS:
        (out / name).write_text("x")
    assert kr.classify("sample", out) == "complete"
    run = tmp_path / "r"
    run.mkdir()
    (run / "manifest.json").write_text('{"steps": {"simulate": {"outputs": {}}}}')
    assert kr.classify("run", run) == "resumable"


def test_the_comparison_finds_a_difference(tmp_path):
    kr = _study_module()
    a = {"x.json": {"params": {"s": {"mean": 1.0, "sd": 0.5}}, "wall_s": 3.0}}
    same = {"x.json": {"params": {"s": {"mean": 1.0, "sd": 0.5}}, "wall_s": 9.0}}
    off = {"x.json": {"params": {"s": {"mean": 1.0 + 1e-9, "sd": 0.5}}, "wall_s": 3.0}}
    assert kr.compare(a, same, 1e-10)["mismatch"] is None  # timings are not results
    assert kr.compare(a, same, 1e-10)["n_values"] == 2
    assert "mean" in kr.compare(a, off, 1e-10)["mismatch"]
    assert kr.compare(a, {"x.json": None}, 1e-10)["mismatch"] == "x.json missing"


@pytest.mark.slow  # an uninterrupted run and 3 interrupted ones with their reruns: minutes
@pytest.mark.parametrize("command", ["run", "sample", "campaign", "validate"])
def test_a_kill_at_any_moment_leaves_a_folder_that_resumes_to_the_same_result(tmp_path, command):
    kr = _study_module()
    # no warm-up run: the moments follow the latest uninterrupted wall time anyway
    record = kr.study([command], 3, 28, 1e-10, tmp_path, log=lambda *a: None, warm_up=False)
    rows = record["commands"][command]["trials"]
    assert len(rows) == 3
    for row in rows:
        assert row["folder"] in ("absent", "complete", "resumable"), row
        assert row["rerun_exit"] == 0, row
        assert row["mismatch"] is None and row["n_values"] > 0, row
        assert row["ok"], row["problems"]
