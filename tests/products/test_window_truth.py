"""The input beam's true window written beside a simulation (issue 17)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import healpy as hp
import numpy as np
import pytest
from astropy.io import fits

from beaminfer.config.scenario import load, loads
from beaminfer.products.window.truth import TRUE_WINDOW_NAMES, default_lmax, write_true_window

MODELS = Path(__file__).resolve().parents[2] / "models"


def _on_axis(text: str, sigma_arcmin: float) -> str:
    """The scenario text with an on-axis circular beam of ``sigma_arcmin``."""
    head, beam = text.split("[beam]", 1)
    lines = [
        ln
        for ln in beam.splitlines()
        if not ln.strip().startswith(("x_star", "y_star", "r ", "r=", "sigma_arcmin"))
    ]
    extra = f"sigma_arcmin = {sigma_arcmin}\nr = 1.0\nx_star = 0.0\ny_star = 0.0\n"
    return head + "[beam]\n" + extra + "\n".join(lines[1:]) + "\n"


def test_on_axis_circular_truth_is_healpy_gauss_beam(tmp_path):
    sc = load(MODELS / "paper_jupiter1_circular.toml")
    sc = loads(_on_axis(sc.text, 14.0), str(MODELS / "on_axis.toml"))
    paths = write_true_window(sc, tmp_path, seed=7)
    assert [p.name for p in paths] == list(TRUE_WINDOW_NAMES)
    ell, bl, bl2 = hp.read_cl(str(paths[0]))
    fwhm_rad = np.radians(14.0 / 60.0) * 2.0 * np.sqrt(2.0 * np.log(2.0))
    ref = hp.gauss_beam(fwhm_rad, lmax=ell.size - 1)
    upto = int(np.argmax(ref < 1e-3)) if np.any(ref < 1e-3) else ref.size
    np.testing.assert_allclose(bl[:upto], ref[:upto], rtol=0, atol=1e-4)
    np.testing.assert_allclose(bl2, bl**2, rtol=1e-12)
    assert ell[-1] == default_lmax(sc) and bl2[-1] < 2e-6  # the table reaches B_l^2 ~ 1e-6


def test_off_axis_truth_differs_from_the_plane_sigma(tmp_path):
    """The off-axis beam's sky dispersions are not the direction-cosine sigma (projection)."""
    sc = load(MODELS / "paper_jupiter1_circular.toml")
    ell, bl, _ = hp.read_cl(str(write_true_window(sc, tmp_path, seed=1)[0]))
    naive = hp.gauss_beam(
        np.radians(sc.beam.sigma_arcmin / 60.0) * 2.3548200450309493, lmax=ell.size - 1
    )
    l300 = 300
    assert abs(bl[l300] / naive[l300] - 1.0) > 1e-4  # projection matters at this precision
    assert abs(bl[l300] / naive[l300] - 1.0) < 0.05  # but it is a small correction


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_simulate_command_writes_the_truth_with_provenance(tmp_path):
    out = tmp_path / "sim"
    cmd = [
        sys.executable,
        "-m",
        "beaminfer",
        "simulate",
        str(MODELS / "paper_jupiter1_elliptical.toml"),
    ]
    res = subprocess.run(
        [*cmd, "--out", str(out), "--seed", "11", "--quiet"], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    for name in TRUE_WINDOW_NAMES:
        assert (out / name).is_file()
        assert str(out / name) in res.stdout
    text = (out / "beam_window_true.csv").read_text()
    assert "# beaminfer_version = " in text and "# seed = 11" in text
    assert "# scenario = paper_jupiter1_elliptical sha256 = " in text
    hdr = fits.getheader(out / "beam_window_true.fits", 1)
    assert hdr["SEED"] == 11
    csv = np.loadtxt(
        out / "beam_window_true.csv", delimiter=",", comments="#", skiprows=1 + text.count("# ")
    )
    ell, bl, _ = hp.read_cl(str(out / "beam_window_true.fits"))
    np.testing.assert_allclose(csv[:, 1], bl, rtol=1e-11)
    from beaminfer.workflow.rundir import HOUSEKEEPING

    assert not [p for p in out.glob(".*") if p.name not in HOUSEKEEPING]  # no temporaries left


def test_unreadable_grid_writes_nothing(tmp_path):
    sc = load(MODELS / "paper_realistic_alpha80.toml")
    text = sc.text.replace(sc.beam.grid_file, "missing_grid.toml")
    bad = loads(text, str(tmp_path / "bad.toml"))
    with pytest.raises(Exception, match="missing_grid"):
        write_true_window(bad, tmp_path, seed=0)
    assert not any(tmp_path.glob("beam_window_true*"))
