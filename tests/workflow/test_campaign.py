"""Focal-plane campaigns: the focal-plane file, each detector's scenario, the 44/70 GHz
scenarios, and a small campaign on a LocalCluster that loses a worker and resumes."""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ensembles import tiny_campaign_config as tiny_config
from helpers import MODELS

from beaminfer.config.focalplane import load, loads
from beaminfer.constants import FWHM_PER_SIGMA, PUBLISHED_TB
from beaminfer.errors import ScenarioError

LFI = MODELS / "focalplanes" / "lfi.toml"
ONE = """
name = "one"
[[detector]]
name = "A"
channel = "70GHz"
frequency_ghz = 70.4
x_star = -0.04
y_star = 0.04
fwhm_arcmin = 13.0
ellipticity = 1.2
net_uk_sqrt_s = 150.0
sample_rate_hz = 78.8
"""


# -- the focal-plane file ----------------------------------------------------------------------
def test_lfi_plane_has_22_radiometers_with_the_published_values():
    fp = load(LFI)
    assert len(fp.detectors) == 22
    assert {c: len(d) for c, d in fp.channels.items()} == {"70GHz": 12, "44GHz": 6, "30GHz": 4}
    by = {d.name: d for d in fp.detectors}
    assert {d.name[:5] for d in fp.detectors} == {f"LFI{h}" for h in range(18, 29)}
    # Planck 2013 results II, Table 6 (LFI-27: 33.09', 1.38) and Table 5 (LFI-27M J1-J2)
    d = by["LFI27M"]
    assert (d.fwhm_arcmin, d.ellipticity) == (33.09, 1.38)
    assert d.beam_sigma_arcmin == pytest.approx(33.09 / (2 * math.sqrt(2 * math.log(2))))
    x, y = d.centre
    assert math.hypot(x, y) == pytest.approx(math.sin(math.radians(4.345)))
    assert math.degrees(math.atan2(y, x)) == pytest.approx(153.981)
    # the shipped package copy is the same file
    assert load("lfi").text == fp.text


def test_unknown_key_is_refused_naming_file_detector_and_key(tmp_path):
    p = tmp_path / "plane.toml"
    p.write_text(ONE.replace("ellipticity = 1.2", "ellipticity = 1.2\nfwhm = 3.0"))
    with pytest.raises(ScenarioError) as err:
        load(p)
    msg = str(err.value)
    assert "unknown key detector[A].fwhm" in msg and str(p) in msg and "\n" not in msg
    p.write_text("colour = 'red'\n" + ONE)
    with pytest.raises(ScenarioError, match="unknown key colour"):
        load(p)
    with pytest.raises(ScenarioError, match=r"defaults\.sigma_arcmin: expected a number"):
        loads("[defaults]\nsigma_arcmin = 'wide'\n" + ONE, "d.toml")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (("x_star = -0.04", "x_star = -0.04\ntheta_deg = 3.0"), "x_star, y_star or as theta"),
        (("fwhm_arcmin = 13.0", "fwhm_arcmin = 13.0\nsigma_arcmin = 5.0"), "one of fwhm"),
        (("ellipticity = 1.2", "ellipticity = 0.8"), "ellipticity"),
        (("net_uk_sqrt_s = 150.0", ""), "net_uk_sqrt_s or white_sigma_mk"),
        (("sample_rate_hz = 78.8", ""), "sample_rate_hz"),
        (('name = "A"', 'name = "A"\n[[detector]]\nname = "A"'), "channel missing"),
    ],
)
def test_bad_detectors_are_refused(change, match):
    with pytest.raises(ScenarioError, match=match):
        loads(ONE.replace(*change), "p.toml")


def test_defaults_table_and_selection():
    text = ONE.replace('channel = "70GHz"\n', "").replace(
        "[[detector]]", '[defaults]\nchannel = "70GHz"\n[[detector]]'
    )
    fp = loads(
        text
        + ONE.replace("[[detector]]", "")
        .replace('name = "one"', "")
        .replace('name = "A"', '[[detector]]\nname = "B"'),
        "p.toml",
    )
    assert [d.channel for d in fp.detectors] == ["70GHz", "70GHz"]
    assert [d.name for d in fp.select(["B"]).detectors] == ["B"]
    with pytest.raises(ScenarioError, match="no detector or channel named C"):
        fp.select(["C"])


def test_synthetic_plane_is_reproducible_and_spans_the_annulus():
    from beaminfer.workflow.campaign.synthetic import synthetic_text

    text = synthetic_text(300, seed=4)
    assert text == synthetic_text(300, seed=4) and text != synthetic_text(300, seed=5)
    fp = loads(text, "s.toml")
    assert len(fp.detectors) == 300
    assert {c: len(d) for c, d in fp.channels.items()} == {"30GHz": 100, "44GHz": 100, "70GHz": 100}
    th = np.degrees(np.arcsin([math.hypot(*d.centre) for d in fp.detectors]))
    assert th.min() >= 2.5 - 1e-9 and th.max() <= 5.5 + 1e-9
    # uniform in solid angle over the annulus: half the detectors inside the mid-area circle
    c_mid = 0.5 * (math.cos(math.radians(2.5)) + math.cos(math.radians(5.5)))
    inside = np.mean(np.cos(np.radians(th)) > c_mid)
    assert abs(inside - 0.5) < 3 * 0.5 / math.sqrt(300)


# -- one detector's scenario -------------------------------------------------------------------
def test_detector_scenario_follows_the_detector():
    from beaminfer.config.scenario import load as load_scenario
    from beaminfer.workflow.campaign.detector import detector_scenario

    base = load_scenario(MODELS / "lfi_campaign.toml")
    fp = load(LFI)
    for det in (fp.detectors[0], fp.detectors[-1]):
        sc = detector_scenario(base, det)
        # the scenario's own sample-rate formula gives the detector's rate back
        assert sc.scanning.sample_rate_hz == pytest.approx(det.sample_rate_hz, rel=1e-12)
        sigma = det.fwhm_arcmin / FWHM_PER_SIGMA
        assert sc.beam.sigma_arcmin == pytest.approx(sigma)
        assert sc.scanning.patch_half_width_deg * 60 == pytest.approx(
            8.0 * sigma * math.sqrt(det.ellipticity)
        )
        assert (sc.beam.x_star, sc.beam.y_star) == det.centre
        assert sc.priors.sigma_median_arcmin == pytest.approx(sigma)
        band = {"30GHz": 30.0, "44GHz": 44.0, "70GHz": 70.0}[det.channel]
        for p in ("jupiter", "saturn"):
            assert sc.targets.t_b_k[p] == PUBLISHED_TB[(p, band)].t_b_k


@pytest.mark.parametrize("freq", [44, 70])
def test_lfi_channel_scenarios_simulate_and_fit(freq):
    """The 44 and 70 GHz single-radiometer scenarios: the simulated peak is the r_k the
    published T_b gives (computed here from the TOD's own geometry), and the MAP fit
    recovers the beam within 3 sd."""
    from beaminfer.config.scenario import load as load_scenario
    from beaminfer.formats.tod import load_transit
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.runtime import enable_float64
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import simulate_transit
    from beaminfer.simulate.transits import find_transits

    enable_float64()
    sc = load_scenario(MODELS / f"lfi_{freq}ghz_jupiter1.toml")
    assert sc.targets.t_b_k["jupiter"] == PUBLISHED_TB[("jupiter", float(freq))].t_b_k
    geom = build_geometry(sc)
    found = find_transits(
        geom, "jupiter", sc.beam.x_star, math.radians(sc.scanning.patch_half_width_deg)
    )
    ds = simulate_transit(sc, geom, "jupiter", 1, found[0], sc.seed)
    a = ds.attrs
    r_k = 1e3 * a["t_b_k"] * a["disc_area_km2"] / a["mean_distance_km"] ** 2 / a["omega_4pi_sr"]
    assert a["true_r_k_mk"] == pytest.approx(r_k)
    assert float(ds["signal_mk"].max()) == pytest.approx(r_k, rel=0.05)
    fit = fit_map(BeamModel("elliptical", [load_transit(ds)], priors=sc.priors))
    for name, truth in (("sigma_arcmin", sc.beam.sigma_arcmin), ("r", sc.beam.r)):
        v, e = fit["params"][name]["value"], fit["params"][name]["error"]
        assert abs(v - truth) < 3 * e, (name, v, e, truth)
    assert 0.8 < fit["chi2_dof"] < 1.2


# -- a campaign on a LocalCluster --------------------------------------------------------------
@pytest.mark.slow
def test_campaign_loses_a_worker_keeps_every_detector_once_and_resumes(tmp_path):
    from distributed import Client, LocalCluster

    from beaminfer.workflow.campaign.command import campaign
    from beaminfer.workflow.campaign.run import result_path, run_campaign

    cfg = tiny_config()
    out = tmp_path / "c"
    killed = []
    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
        ) as cluster,
        Client(cluster) as c,
    ):
        c.wait_for_workers(2, timeout=60)
        pids = c.run(os.getpid)

        def kill_when_busy():
            for _ in range(600):
                busy = [w for w, tasks in c.processing().items() if tasks]
                if busy:
                    time.sleep(3.0)  # part way through its detector
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append(busy[0])
                    return
                time.sleep(0.1)

        killer = threading.Thread(target=kill_when_busy, daemon=True)
        killer.start()
        res = run_campaign(
            cfg, out, scheduler=cluster.scheduler_address, batch_size=2, progress=False
        )
        killer.join(timeout=30)
    assert killed, "no worker was killed"
    assert [r["name"] for r in res] == ["LFI18S", "LFI18M", "LFI23M"]
    files = sorted(p.name for p in (out / "detectors").iterdir())
    assert files == ["LFI18M.json", "LFI18S.json", "LFI23M.json"]  # once each, no temporaries
    for r in res:
        assert r["status"] == "ok", r.get("error")
        assert r["max_abs_z"] < 4.5  # 8 parameters, short chains
        assert json.loads(result_path(out, r["name"]).read_text()) == r

    # a rerun submits nothing: no cluster, files untouched
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "detectors").iterdir()}
    t0 = time.perf_counter()
    assert run_campaign(cfg, out, progress=False) == res
    assert time.perf_counter() - t0 < 5
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())

    # one detector's input changes (its NET): only it is redone, and the products follow
    text = LFI.read_text()
    i = text.index('name = "LFI23M"')
    j = text.index("net_uk_sqrt_s = 152.0", i)
    changed = tiny_config(
        text[:j] + "net_uk_sqrt_s = 160.0" + text[j + len("net_uk_sqrt_s = 152.0") :]
    )
    summary = campaign(changed, out, n_workers=1, progress=False)
    after = {p: p.stat().st_mtime_ns for p in (out / "detectors").iterdir()}
    assert [p.name for p, t in after.items() if t != mtimes[p]] == ["LFI23M.json"]
    assert summary["n_ok"] == 3
    tb = json.loads((out / "channels.json").read_text())["channels"]["70GHz"]["planets"]["jupiter"]
    assert tb["n_transits"] == 3 and tb["truth_in_ci95"], tb["t_b_k"]
    import pandas as pd
    import xarray as xr

    df = pd.read_csv(out / "results.csv")
    assert list(df["name"]) == ["LFI18S", "LFI18M", "LFI23M"]
    ds = xr.load_dataset(out / "results.nc", engine="h5netcdf")
    assert ds["r_k_mk"].shape == (3, 1, 3) and "beaminfer_version" in ds.attrs
    page = (out / "focalplane.html").read_text()
    assert page.count("<img") == 3 and "LFI23M" in page
    assert Path(out / "campaign.json").is_file()


def test_bad_scheduler_and_batch_are_refused_before_anything_is_written(tmp_path):
    from beaminfer.errors import BeamInferError
    from beaminfer.workflow.campaign.run import run_campaign

    out = tmp_path / "c"
    with pytest.raises(BeamInferError, match="tcp://HOST:PORT"):
        run_campaign(tiny_config(), out, scheduler="127.0.0.1:8786", progress=False)
    with pytest.raises(BeamInferError, match="--batch must be >= 1"):
        run_campaign(tiny_config(), out, batch_size=0, progress=False)
    assert not out.exists()
    with pytest.raises(ScenarioError, match="no detector or channel named LFI99M"):
        from beaminfer.workflow.campaign.command import make_config

        make_config(LFI, detectors=["LFI99M"])
