"""The IMO reader: litebird_sim's instrument-model JSON layout into beaminfer's focal plane.

The fixture is written by hand in the IMO flat-file layout (entities, quantities,
data_files with detector_info metadata, releases), not produced by litebird_sim.
``BEAMINFER_LBS_IMO=/path/to/schema.json.gz`` also runs the reader on litebird_sim's
shipped PTEP IMO (4508 detectors).
"""

from __future__ import annotations

import gzip
import json
import math
import os

import numpy as np
import pytest
from helpers import IMO_DETECTORS as DETECTORS
from helpers import imo_quat as _quat
from helpers import write_imo as _imo
from scipy.spatial.transform import Rotation

from beaminfer.config.focalplane import load as load_focal_plane
from beaminfer.errors import BeamInferError, ScenarioError
from beaminfer.ingest.imo import cmb_to_rj, imo_focal_plane, quaternion_offsets

H, K_B, T_CMB = 6.62607015e-34, 1.380649e-23, 2.7255


def test_values_equal_the_imo_and_the_net_is_converted(tmp_path):
    fp = imo_focal_plane(_imo(tmp_path))
    assert [d.name for d in fp.detectors] == [r[0] for r in DETECTORS]
    for d, (_, ch, nu, fwhm, ell, psi, net, fk, alpha, _) in zip(
        fp.detectors, DETECTORS, strict=True
    ):
        assert d.channel == ch and d.frequency_ghz == nu
        assert d.fwhm_arcmin == fwhm and d.ellipticity == ell
        assert d.psi_ell_deg == pytest.approx(math.degrees(psi), abs=1e-12)
        assert d.f_knee_hz == pytest.approx(fk / 1000.0) and d.slope == alpha
        x = H * nu * 1e9 / (K_B * T_CMB)
        assert d.net_uk_sqrt_s == pytest.approx(net * x**2 * np.exp(x) / (np.exp(x) - 1) ** 2)
    # LiteBIRD M1-140: 54 uK_CMB s^1/2 is ~33 uK_RJ s^1/2
    assert 0.6 < cmb_to_rj(140.0) < 0.63


def test_offsets_from_the_quaternions_against_an_independent_rotation(tmp_path):
    fp = imo_focal_plane(_imo(tmp_path))
    for d, q in zip(fp.detectors, [r[-1] for r in DETECTORS], strict=True):
        los = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
        assert d.centre == pytest.approx((los[0], los[1]), abs=1e-12)
        assert d.quat == pytest.approx(tuple(q), abs=1e-12)
    # and against the angles the quaternions were built from
    th, ph = math.radians(7.0), math.radians(200.0)
    xy = quaternion_offsets(_quat(7, 200, -40))
    np.testing.assert_allclose(xy, [math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph)])


def test_channel_and_detector_selection_and_release(tmp_path):
    path = _imo(tmp_path, gz=True)
    assert [d.name for d in imo_focal_plane(path, channels=["L1-040"]).detectors] == [
        "003_L1_040_T"
    ]
    both = imo_focal_plane(path, channels=["L1-040"], detectors=["001_M1_140_B"])
    assert {d.name for d in both.detectors} == {"001_M1_140_B", "003_L1_040_T"}
    with pytest.raises(BeamInferError, match="M9-999"):
        imo_focal_plane(path, channels=["M9-999"])
    # the last release by default; the older one on request
    assert imo_focal_plane(path).detectors[0].fwhm_arcmin == 30.8
    old = imo_focal_plane(path, release="v0.9")
    assert {d.name: d.fwhm_arcmin for d in old.detectors}["001_M1_140_T"] == 40.0
    with pytest.raises(BeamInferError, match="no release"):
        imo_focal_plane(path, release="v7")


def test_written_plane_loads_and_feeds_the_precessing_law(tmp_path):
    from importlib.resources import files

    from beaminfer.cli import main
    from beaminfer.config.scenario import load
    from beaminfer.workflow.campaign.detector import detector_scenario

    out = tmp_path / "m1.toml"
    rc = main(["focalplane", "imo", str(_imo(tmp_path)), "--channel", "M1-140", "--out", str(out)])
    assert rc == 0
    fp = load_focal_plane(out)
    assert len(fp.detectors) == 3 and set(fp.channels) == {"M1-140"}
    sc = load(str(files("beaminfer") / "data" / "scenarios" / "litebird_jupiter.toml"))
    det = fp.detectors[2]
    dsc = detector_scenario(sc, det, one_over_f=False)
    assert dsc.beam.detector_quat == pytest.approx(det.quat)
    assert (dsc.beam.x_star, dsc.beam.y_star) == (0.0, 0.0)
    assert dsc.beam.eps_deg == pytest.approx(det.psi_ell_deg)
    # a quaternion that does not point at the stated centre is refused
    bad = out.read_text().replace(f"x_star = {det.x_star!r}", "x_star = 0.01", 1)
    assert bad != out.read_text()
    out.write_text(bad)
    with pytest.raises(ScenarioError, match="line of sight"):
        load_focal_plane(out)


def test_refuses_a_file_that_is_not_an_imo(tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"detectors": []}))
    with pytest.raises(BeamInferError, match="data_files"):
        imo_focal_plane(p)


@pytest.mark.skipif(
    not os.environ.get("BEAMINFER_LBS_IMO"), reason="BEAMINFER_LBS_IMO: litebird_sim's IMO file"
)
def test_litebird_sims_shipped_imo():
    path = os.environ["BEAMINFER_LBS_IMO"]
    fp = imo_focal_plane(path)
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        raw = json.load(f)
    meta = {
        f["metadata"]["name"]: f["metadata"]
        for f in raw["data_files"]
        if f["name"] == "detector_info"
    }
    assert len(fp.detectors) == len(meta) == 4508
    for d in fp.detectors:
        m = meta[d.name]
        assert d.fwhm_arcmin == m["fwhm_arcmin"] and d.ellipticity == m["ellipticity"]
        assert d.net_uk_sqrt_s == pytest.approx(m["net_ukrts"] * cmb_to_rj(m["bandcenter_ghz"]))
    assert len(imo_focal_plane(path, channels=["M1-140"]).detectors) == 366
