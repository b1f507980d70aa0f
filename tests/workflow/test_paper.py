"""beaminfer paper: the paper's tables as package data, the comparison, the outputs."""

import csv
import json
import math
from pathlib import Path

import pytest

from beaminfer.cli import main
from beaminfer.workflow.paper.compute import _row
from beaminfer.workflow.paper.tables import load_tables

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "paper"


def test_tables_are_the_papers():
    tabs = load_tables()
    assert [e["event"] for e in tabs["table1"]] == [
        "Jupiter I", "Jupiter II", "Saturn I", "Saturn II"
    ]  # fmt: skip
    assert [e["r_k_mk"] for e in tabs["table1"]] == [35.8297, 35.4743, 7.8543, 7.8229]
    assert len(tabs["table2"]) == 15
    j1 = tabs["table2"][4]
    assert (j1["case"], j1["event"]) == ("elliptical beam", "Jupiter I")
    assert j1["sigma_arcmin"] == [14.0095, 0.0088] and j1["r_k_mk"] == [35.876, 0.032]
    assert tabs["table2"][8]["chi2_dof"] == 1.329  # the pointing-error row
    assert tabs["table2"][12]["fit"] == "circular" and "r" not in tabs["table2"][12]
    for e in tabs["table2"]:
        assert (ROOT / "models" / e["scenario"]).is_file()


@pytest.mark.skipif(not (SHARED / "table2_fits.csv").is_file(), reason="no paper transcript")
def test_tables_match_the_transcribed_csv():
    lines = (SHARED / "table2_fits.csv").read_text().splitlines()
    rows = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    for want, got in zip(rows, load_tables()["table2"], strict=True):
        assert got["event"] == want["event"] and got["fit"] == want["fit"]
        assert got["sigma_arcmin"] == [float(want["sigma_arcmin"]), float(want["sigma_err"])]
        assert got["chi2_dof"] == float(want["chi2_dof"])


def test_difference_in_combined_sd():
    row = _row("2", "c", "e", "elliptical", "r_k", "mK", 35.876, 0.032, 35.80, 0.046)
    assert row["diff_sd"] == pytest.approx((35.80 - 35.876) / math.hypot(0.032, 0.046))
    assert row["error_ratio"] == pytest.approx(0.046 / 0.032)


def test_missing_models_folder_is_one_line(tmp_path, capsys):
    assert main(["paper", "--out", str(tmp_path), "--models", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "models folder not found" in err[0]
    assert not list(tmp_path.iterdir())


#: measured 2026-12-16 with the 2004-05-01 start: -0.36, -0.25, +0.42, +0.38 % (with the
#: earlier 2006-01-01 start Jupiter II was +1.81 %, Saturn I/II -1.30/-1.74 %)
@pytest.mark.slow
def test_quick_table1_within_one_percent(tmp_path, capsys):
    out = tmp_path / "p"
    assert main(["paper", "--out", str(out), "--quick", "--models", str(ROOT / "models")]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["paper.csv", "paper.html", "paper.json"]
    rows = list(csv.DictReader((out / "paper.csv").read_text().splitlines()))
    record = json.loads((out / "paper.json").read_text())
    assert record["beaminfer_version"] and record["quick"] is True
    assert "Table 2: MAP fits" in (out / "paper.html").read_text()
    t2 = [r for r in rows if r["table"] == "2"]
    assert {r["parameter"] for r in t2} >= {"sigma", "r", "r_k", "chi2/DOF"}
    sigma = next(r for r in t2 if r["parameter"] == "sigma")
    assert abs(float(sigma["diff_sd"])) < 4  # a fit of the same beam, another noise draw
    t1 = {r["event"]: float(r["rel_diff"]) for r in rows if r["table"] == "1"}
    print("Table 1 r_k, ours vs paper (relative):", t1)
    assert set(t1) == {"Jupiter I", "Jupiter II", "Saturn I", "Saturn II"}
    off = {k: f"{100 * v:+.2f} %" for k, v in t1.items() if abs(v) > 0.01}
    assert not off, f"Table 1 r_k beyond 1 % of the paper: {off}"
