"""``beaminfer noise`` recovers the simulated white level and knee frequency."""

from __future__ import annotations

import json

import pytest
from helpers import MODELS, simulate_one

from beaminfer.cli import main
from beaminfer.formats.files import sha256_file
from beaminfer.products.noise import read_noise


@pytest.fixture(scope="module")
def circle_tod(tmp_path_factory):
    """Jupiter I, every circle, 2.5 deg patch, 10' steps (36 Hz), f_knee 0.1 Hz."""
    out = tmp_path_factory.mktemp("noise_tod")
    return simulate_one(
        MODELS / "paper_jupiter1_elliptical.toml",
        out,
        scanning={"sampling": "circle", "patch_half_width_deg": 2.5, "sample_step_arcmin": 10.0},
        noise={"f_knee_hz": 0.1, "slope": 1.0},
    )[0]


def test_noise_recovers_knee_and_white_level(circle_tod, tmp_path, capsys):
    assert main(["noise", str(circle_tod), "--out", str(tmp_path)]) == 0
    path = tmp_path / f"noise_{circle_tod.stem}.json"
    doc = read_noise(path)
    assert doc["inputs"][0]["sha256"] == sha256_file(circle_tod)
    est, truth = doc["estimate"], doc["truth"]
    assert truth["f_knee_hz"] == 0.1
    assert abs(est["sigma_mk"] / truth["noise_sigma_mk"] - 1) < 0.02
    assert abs(est["f_knee_hz"] / 0.1 - 1) < 0.2
    assert abs(est["slope"] - 1.0) < 3 * est["slope_err"] + 0.05
    assert 0 < est["f_knee_err_hz"] < 0.05 and 0 < est["sigma_err_mk"] < 0.01
    assert "f_knee" in capsys.readouterr().out
    # the file is not overwritten without --force
    assert main(["noise", str(circle_tod), "--out", str(tmp_path)]) == 2


def test_noise_file_rule_and_bad_file(circle_tod, tmp_path):
    from beaminfer.errors import BeamInferError
    from beaminfer.products.noise import noise_path

    assert noise_path(circle_tod) == circle_tod.parent / f"noise_{circle_tod.stem}.json"
    bad = tmp_path / "noise_x.json"
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(BeamInferError):
        read_noise(bad)
