"""A LiteBIRD channel's campaign converges on every detector (issue 32).

The channel is M1-140 of the hand-written IMO fixture (``tests/helpers.py``: three
detectors 0, 3 and 7 deg off the boresight, f_knee 20-25 mHz), read by ``beaminfer
focalplane imo``, then run by ``beaminfer campaign`` with LiteBIRD's precessing scan over
two weeks (``litebird_jupiter.toml``), ``--noise white`` (1/f noise across passes hours apart
is not modelled with the precessing law: the scenario refuses it, and the campaign
records that refusal per detector) and the shipped NUTS settings, 4 x (300 + 1000).
``BEAMINFER_LBS_IMO`` points the same check at litebird_sim's shipped IMO (a handful of
its M1-140 detectors).
"""

from __future__ import annotations

import json
import os
from importlib.resources import files

import pytest
from helpers import write_imo

from beaminfer.cli import main
from beaminfer.constants import ESS_MIN, R_HAT_MAX

SCENARIO = str(files("beaminfer") / "data" / "scenarios" / "litebird_jupiter.toml")


def _plane(tmp_path):
    """The M1-140 channel's focal-plane file: the fixture's, or a few of the real IMO's."""
    out = tmp_path / "m1_140.toml"
    real = os.environ.get("BEAMINFER_LBS_IMO")
    args = ["focalplane", "imo", real or str(write_imo(tmp_path)), "--channel", "M1-140"]
    if real:  # a handful of the real channel's 366: one wafer's first pairs
        from beaminfer.ingest.imo import imo_focal_plane

        names = [d.name for d in imo_focal_plane(real, channels=["M1-140"]).detectors][:4]
        args += [a for n in names for a in ("--detector", n)]
    assert main([*args, "--out", str(out)]) == 0
    return out


@pytest.mark.slow  # three detectors, 4 x (300 + 1000) NUTS each: minutes on 2 loaded cores
def test_a_litebird_channel_campaign_converges_on_every_detector(tmp_path):
    plane, out = _plane(tmp_path), tmp_path / "campaign"
    rc = main(
        [
            "campaign", str(plane), "--scenario", SCENARIO, "--out", str(out),
            "--noise", "white", "--workers", "1", "--dashboard", "none", "--quiet",
        ]
    )  # fmt: skip
    assert rc == 0
    summary = json.loads((out / "campaign.json").read_text())
    assert summary["settings"]["noise"] == "white"
    recs = [json.loads(p.read_text()) for p in sorted((out / "detectors").glob("*.json"))]
    assert len(recs) == summary["n_detectors"] >= 3
    for rec in recs:
        assert rec["status"] == "ok", rec.get("error")
        assert rec["noise"] == "white", rec["name"]
        assert rec["max_r_hat"] < R_HAT_MAX, (rec["name"], rec["max_r_hat"])
        assert min(rec["min_ess_bulk"], rec["min_ess_tail"]) >= ESS_MIN, rec["name"]
        assert rec["divergences"] == 0 and rec["converged"], rec["name"]
        assert rec["max_abs_z"] < 4.0, (rec["name"], rec["max_abs_z"])  # psi included
        assert rec["transits"][0]["n_passes"] >= 20, rec["name"]
    assert summary["n_converged"] == len(recs)
    tb = summary["tb"]["M1-140"]["jupiter"]
    assert tb["input_in_ci95"], tb


def test_the_channel_is_planned_as_one_task_and_its_one_over_f_refused_per_detector(tmp_path):
    """The campaign's set-up of the channel, without sampling (the fast part of the check
    above): the IMO's M1-140 detectors, planned as one task (one channel, one sample
    rate); each detector's white-noise scenario keeps the precessing law, and its 1/f
    noise (f_knee 20-25 mHz in the fixture) is refused with that law by a message naming
    the way out."""
    from beaminfer.errors import BeamInferError
    from beaminfer.workflow.campaign.compute import CampaignConfig
    from beaminfer.workflow.campaign.detector import detector_scenario
    from beaminfer.workflow.campaign.plan import plan_tasks

    with open(SCENARIO) as fh:
        scenario_text = fh.read()
    cfg = CampaignConfig(_plane(tmp_path).read_text(), scenario_text, noise="white")
    dets = cfg.focal_plane.detectors
    names = [d.name for d in dets]
    assert len(names) >= 3 and {d.channel for d in dets} == {"M1-140"}
    assert len({d.sample_rate_hz for d in dets}) == 1
    tasks = plan_tasks(cfg, names, batch_size=8)
    assert len(tasks) == 1 and sorted(tasks[0][1]) == sorted(names)
    for det in dets:
        white = detector_scenario(cfg.scenario, det, one_over_f=False)
        assert white.noise.f_knee_hz == 0.0 and white.scanning.spin_axis_law == "precessing"
        assert det.f_knee_hz > 0
        with pytest.raises(BeamInferError, match="campaign --noise white"):
            detector_scenario(cfg.scenario, det, one_over_f=True)
