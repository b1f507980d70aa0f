"""Campaign inputs beyond the in-memory white-noise simulation: imported TODs (written by
``beaminfer simulate`` from the campaign's own detector scenarios), TODs whose nominal
centre is the detector's focal-plane position, and 1/f noise."""

from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
import pytest
from ensembles import tiny_campaign_config as tiny_config

from beaminfer.errors import TODError

NAMES = ["LFI18M", "LFI23M"]


def _cfg(**changes):
    cfg = tiny_config()
    cfg = dataclasses.replace(cfg, detectors=tuple(NAMES), **changes)
    from beaminfer.workflow.campaign.engine import NutsSettings

    return dataclasses.replace(cfg, nuts=NutsSettings(2, 120, 120))


@pytest.fixture(scope="module")
def simulated_tods(tmp_path_factory):
    """Each detector's scenario (``write_scenarios``, the library of ``beaminfer campaign
    --write-scenarios``), then ``beaminfer simulate`` of it, per detector."""
    from beaminfer.cli import main
    from beaminfer.workflow.campaign.command import write_scenarios

    root = tmp_path_factory.mktemp("tods")
    cfg = _cfg()
    files = write_scenarios(cfg, root / "c")
    assert [f.name for f in files] == [f"{n}.toml" for n in NAMES]
    for name, sc_file in zip(NAMES, files, strict=True):
        assert main(["simulate", str(sc_file), "--out", str(root / "t" / name), "--quiet"]) == 0
    # the command writes the same files for the same campaign (here: seed 3, 8 sigmas)
    plane, scen = root / "plane.toml", root / "campaign.toml"
    plane.write_text(cfg.focal_plane_toml)
    scen.write_text(cfg.scenario_toml)
    args = ["campaign", str(plane), "--scenario", str(scen), "--detectors", *NAMES, "--seed", "3"]
    assert main([*args, "--noise", "white", "--out", str(root / "d"), "--write-scenarios"]) == 0
    cli_cfg = dataclasses.replace(cfg, patch_sigmas=8.0)
    written = write_scenarios(cli_cfg, root / "e")
    for f in written:
        assert (root / "d" / "scenarios" / f.name).read_text() == f.read_text()
    return cfg, root / "t"


def test_imported_tods_give_the_in_memory_posterior(simulated_tods):
    """The simulator's files, read back, are the campaign's own TODs (same seed): the
    same MAP and NUTS posterior; their nominal centre (the detector's own position) is
    moved to the boresight, so the two detectors still run in one batch."""
    from beaminfer.workflow.campaign.compute import DetectorRunner

    cfg, tods = simulated_tods
    imported = dataclasses.replace(cfg, tod_dir=str(tods))
    runner = DetectorRunner(imported)
    sc, datasets = runner.transits(runner.detectors["LFI23M"])
    det = runner.detectors["LFI23M"]
    assert (datasets[0].attrs["x_star_nominal_tod"], datasets[0].attrs["y_star_nominal_tod"]) == (
        pytest.approx(det.centre[0]),
        pytest.approx(det.centre[1]),
    )
    assert (datasets[0].attrs["x_star_nominal"], datasets[0].attrs["y_star_nominal"]) == (0.0, 0.0)
    mem = DetectorRunner(cfg).run(NAMES)
    imp = runner.run(NAMES)
    for a, b in zip(mem, imp, strict=True):
        assert a["status"] == b["status"] == "ok", (a.get("error"), b.get("error"))
        assert a["input_hash"] != b["input_hash"]  # the files' SHA-256 are part of it
        assert b["chi2_dof_map"] == pytest.approx(a["chi2_dof_map"], rel=1e-9)
        for name, pa in a["params"].items():
            pb = b["params"][name]
            assert pb["truth"] == pytest.approx(pa["truth"], rel=1e-12, abs=1e-15)
            assert abs(pb["mean"] - pa["mean"]) < 0.01 * pa["sd"], name
            assert pb["sd"] == pytest.approx(pa["sd"], rel=0.01), name
        assert a["max_abs_z"] < 4.0
        # the engine's NUTS programs on a CPU: one fit each (lockstep batches cost more)
        import jax

        if jax.default_backend() == "cpu":
            assert a["nuts_batch_size"] == b["nuts_batch_size"] == 1


def test_imported_tods_are_checked_before_anything_runs(simulated_tods, tmp_path):
    from beaminfer.workflow.campaign.run import run_campaign

    cfg, tods = simulated_tods
    bad = tmp_path / "tods"
    shutil.copytree(tods, bad)
    imported = dataclasses.replace(cfg, tod_dir=str(bad))
    out = tmp_path / "out"
    target = bad / "LFI18M" / "jupiter_1.nc"
    # the other detector's file: simulated for another beam centre
    shutil.copy(bad / "LFI23M" / "jupiter_1.nc", target)
    with pytest.raises(TODError, match=r"LFI18M.*beam centred at") as err:
        run_campaign(imported, out, progress=False)
    assert str(target) in str(err.value) and "\n" not in str(err.value)
    # damaged bytes
    data = bytearray((bad / "LFI23M" / "jupiter_1.nc").read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = b"\xff" * 64
    target.write_bytes(bytes(data))
    with pytest.raises(TODError, match=r"detector LFI18M: .*jupiter_1\.nc: (not a readable|data)"):
        run_campaign(imported, out, progress=False)
    # missing
    target.unlink()
    with pytest.raises(TODError, match=r"detector LFI18M: TOD file not found: .*jupiter_1\.nc"):
        run_campaign(imported, out, progress=False)
    assert not out.exists()


def test_own_nominal_centre_is_a_reparametrisation(simulated_tods):
    """A TOD whose nominal centre is its detector's position needs a program of its own
    (the centre is a trace constant); rebased to the boresight it shares the batch's
    structure and its MAP is the same beam, centre and r_k."""
    import xarray as xr

    from beaminfer.formats.tod import load_transit, read_tod
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.workflow.campaign.compute import DetectorRunner
    from beaminfer.workflow.campaign.engine import _group_key
    from beaminfer.workflow.campaign.tods import rebase_nominal

    cfg, tods = simulated_tods
    runner = DetectorRunner(cfg)
    own, rebased = [], []
    for name in NAMES:
        sc = runner.scenario(runner.detectors[name])
        ds = read_tod(tods / name / "jupiter_1.nc")
        assert isinstance(ds, xr.Dataset)
        own.append(BeamModel("elliptical", [load_transit(ds)], priors=sc.priors, noise="white"))
        rebased.append(
            BeamModel(
                "elliptical", [load_transit(rebase_nominal(ds))], priors=sc.priors, noise="white"
            )
        )
    assert _group_key(own[0]) != _group_key(own[1])
    assert _group_key(rebased[0]) == _group_key(rebased[1])
    fa, fb = fit_map(own[0]), fit_map(rebased[0])
    for name in ("sigma_arcmin", "r", "x_star", "y_star"):
        a, b = fa["params"][name], fb["params"][name]
        assert abs(a["value"] - b["value"]) < 1e-4 * a["error"], name
        assert b["error"] == pytest.approx(a["error"], rel=1e-3), name


def test_one_over_f_campaign_recovers_the_inputs():
    """Two LFI radiometers with their 1/f noise (f_knee 19.7 mHz, slope 1.2) simulated and
    fitted with the correlated likelihood: every input within 3.5 sd (short chains)."""
    from beaminfer.workflow.campaign.compute import DetectorRunner

    cfg = _cfg(noise="auto")
    runner = DetectorRunner(cfg)
    det = runner.detectors["LFI18M"]
    sc, datasets = runner.transits(det)
    assert sc.noise.f_knee_hz == det.f_knee_hz > 0
    # the simulated noise has the 1/f excess over the white level: its variance exceeds
    # sigma^2 (ring-averaged 1/f adds a per-ring offset)
    ds = datasets[0]
    noise = ds["noise_mk"].values
    assert np.var(noise) > 1.2 * float(ds.attrs["noise_sigma_mk"]) ** 2
    res = runner.run(NAMES)
    for r in res:
        assert r["status"] == "ok", r.get("error")
        assert r["noise"] == "correlated"
        assert r["max_abs_z"] < 3.5, (r["name"], r["max_abs_z"])
        assert r["max_r_hat"] < 1.05 and r["divergences"] == 0
        assert math.isfinite(r["transits"][0]["r_k_mk"]["z"])
    white = DetectorRunner(dataclasses.replace(cfg, noise="white"))
    assert white.scenario(det).noise.f_knee_hz == 0.0
