"""``campaign --model``: auto and the Gauss-Hermite families, per detector (issue 32)."""

from __future__ import annotations

import math
from importlib.resources import files

import pytest

from beaminfer.beams import registry
from beaminfer.errors import BeamInferError
from beaminfer.workflow.campaign.command import make_config
from beaminfer.workflow.campaign.compute import DetectorRunner

SCENARIO = files("beaminfer") / "data" / "scenarios" / "litebird_jupiter.toml"

#: One MFT-like detector (M1-140), 0.3 deg off the boresight, elliptical.
PLANE = """
name = "m1"
[[detector]]
name = "M1A"
channel = "M1-140"
frequency_ghz = 140.0
x_star = 0.004
y_star = -0.003
fwhm_arcmin = 30.8
ellipticity = 1.1
psi_ell_deg = 25.0
net_uk_sqrt_s = 33.3
sample_rate_hz = 31.0
"""


def _config(tmp_path, model, **kw):
    fp = tmp_path / "m1.toml"
    fp.write_text(PLANE)
    return make_config(
        fp, str(SCENARIO), model=model, chains=2, draws=150, warmup=150, noise="white", **kw
    )


def test_the_cli_offers_what_run_offers(tmp_path):
    from beaminfer.cli import build_parser

    parser = build_parser()
    for kind in registry.choices(auto=True):
        args = parser.parse_args(["campaign", "lfi", "--out", str(tmp_path), "--model", kind])
        assert args.model == kind
    with pytest.raises(SystemExit):
        parser.parse_args(["campaign", "lfi", "--out", str(tmp_path), "--model", "hermite9"])
    cfg = _config(tmp_path, "hermite4w")
    assert cfg.model == "hermite4w" and "order_cap" not in cfg.settings()
    auto = _config(tmp_path, "auto", order_cap=4)
    assert auto.settings()["order_cap"] == 4
    with pytest.raises(BeamInferError, match="order_cap"):
        _config(tmp_path, "auto", order_cap=12)


@pytest.mark.slow
def test_auto_and_hermite_per_detector_on_litebird_passes(tmp_path):
    """auto keeps a model LOO cannot beat on a Gaussian beam; hermite3's series is ~0."""
    (rec,) = DetectorRunner(_config(tmp_path, "auto", order_cap=4)).run(["M1A"])
    assert rec["status"] == "ok", rec.get("error")
    sel = rec["selection"]
    assert sel["fitted"][:2] == ["elliptical", "hermite3"] and sel["approximation"] == "laplace"
    assert rec["model"] == sel["selected"] in sel["fitted"]
    assert all(abs(c - 1.0) < 0.1 for c in sel["chi2_dof_map"].values())
    assert rec["transits"][0]["n_passes"] >= 20
    (h3,) = DetectorRunner(_config(tmp_path, "hermite3")).run(["M1A"])
    assert h3["status"] == "ok" and h3["model"] == "hermite3", h3.get("error")
    assert set(h3["shape_params"]) == {"a30", "a21", "a12", "a03"}
    for name, p in {**h3["params"], **h3["shape_params"]}.items():
        assert math.isfinite(p["z"]) and abs(p["z"]) < 4.0, (name, p)
    assert len(h3["draws"]["plane_factor"]) == len(h3["draws"]["sigma_arcmin"])
