"""The CMB study's realistic beam from the physical-optics model (issues 6 -> 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import MODELS


def test_physical_optics_realistic_beam_is_wired(tmp_path):
    from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam
    from beaminfer.studies.cmb.beams import build_beams
    from beaminfer.studies.cmb.config import read_cmb_config

    cfg, _ = read_cmb_config(MODELS / "cmb_realistic_alpha80.toml")
    beams = build_beams(cfg, ["realistic", "elliptical"])
    real = beams["realistic"]
    assert real.params["kind"] == "physical_optics"
    gb = physical_optics_beam(load_physical_optics(MODELS / "beams/realistic_30ghz.toml"))
    du, dv = gb.peak_offset()
    # the response the study convolves is the grid beam's, peaked off centre by the coma
    np.testing.assert_allclose(real.response(du, dv), 1.0, atol=2e-3)
    assert math.hypot(du, dv) * 10800 / math.pi > 1.0
    assert real.theta_max_rad > 1.5 * math.radians(33 / 60)


# slow (issue 27, ~4 s): the Sect. 3.3 ordering end to end; the beam's wiring stays fast above
@pytest.mark.slow
def test_study_with_physical_optics_beam_orders_as_the_paper(tmp_path):
    """Sect. 3.3 with the default realistic beam and its Sect. 3.2 fits (one circle, lmax 700)."""
    import json

    from beaminfer.studies.cmb.run import run_cmb_study

    run_cmb_study(MODELS / "cmb_realistic_alpha80.toml", tmp_path, lmax=700, mmax=6, circles=1)
    doc = json.loads((tmp_path / "cmb_rms.json").read_text())
    assert doc["realistic_is_standin"] is False
    rms = doc["rms_uk"]
    # the paper: elliptical-realistic the smallest, by about a factor 3 (ours ~2.3)
    assert rms["elliptical-realistic"] < rms["elliptical-circular"] / 1.8
    assert rms["elliptical-realistic"] < rms["circular-realistic"] / 1.8
    assert 0.5 < rms["elliptical-realistic"] < 5.0  # uK, the paper's 1.7
