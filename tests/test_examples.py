"""Every script in examples/ runs with small draw counts and gives a sensible result."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest
from helpers import MODELS, ROOT

EXAMPLES = ROOT / "examples"
SMALL = {"BEAMINFER_EXAMPLE_DRAWS": "100", "BEAMINFER_EXAMPLE_WARMUP": "100"}
SIGMA_TRUE = 14.01381


def small_scenario(transits=(1,)) -> str:
    """Paper Jupiter I/II with a 1.5 deg patch (fewer samples, same beam)."""
    text = (MODELS / "paper_elliptical.toml").read_text()
    text = text.replace("patch_half_width_deg = 4.15", "patch_half_width_deg = 1.5")
    text = text.replace('planets = ["jupiter", "saturn"]', 'planets = ["jupiter"]')
    text = text.replace("transits = [1, 2]", f"transits = {list(transits)}")
    assert "1.5" in text and '["jupiter"]' in text
    return text


def run_example(name, *args, cwd) -> str:
    env = dict(os.environ, **SMALL, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A TOD file of Jupiter I (small patch) and its beaminfer posterior file."""
    import beaminfer
    from beaminfer.formats.tod import write_tod

    d = tmp_path_factory.mktemp("examples")
    (d / "small.toml").write_text(small_scenario((1, 2)))
    (ds,) = beaminfer.simulate_scenario(d / "small.toml")[:1]
    tod = write_tod(ds, d / "jupiter_1.nc")
    idata = beaminfer.sample([tod], chains=2, draws=200, warmup=100, seed=1)
    post = d / "posterior.nc"
    idata.to_netcdf(str(post), engine="h5netcdf")
    return {"dir": d, "tod": tod, "posterior": post, "t_b_k": float(ds.attrs["t_b_k"])}


def test_every_example_has_a_docstring_saying_what_it_shows():
    import ast

    scripts = sorted(p for p in EXAMPLES.glob("*.py") if not p.name.startswith("_"))
    assert len(scripts) >= 4
    for p in scripts:
        doc = ast.get_docstring(ast.parse(p.read_text()))
        assert doc and len(doc.splitlines()) > 3 and "python examples/" in doc, p.name


@pytest.mark.slow
def test_sample_with_numpyro(written, tmp_path):
    import arviz as az

    out = run_example(
        "sample_with_numpyro.py", "--tod", written["tod"], "--out", tmp_path, cwd=tmp_path
    )
    assert "sigma_arcmin" in out
    idata = az.from_netcdf(str(tmp_path / "posterior_numpyro.nc"))
    sig = np.asarray(idata.posterior["sigma_arcmin"])
    assert sig.shape == (2, 100)
    assert abs(sig.mean() - SIGMA_TRUE) < 0.1  # posterior sd ~0.02 arcmin


@pytest.mark.slow
def test_arviz_diagnostics(written, tmp_path):
    out = run_example(
        "arviz_diagnostics.py",
        written["posterior"],
        written["tod"],
        "--ppc-draws",
        "30",
        "--out",
        tmp_path,
        cwd=tmp_path,
    )
    for f in ("trace.png", "rank.png", "pair.png", "ppc.png"):
        assert (tmp_path / f).stat().st_size > 5000, f
    chi2_n = float(re.search(r"chi2/N = ([0-9.]+)", out).group(1))
    assert 0.9 < chi2_n < 1.15  # white noise: the data scatter about the predictive mean
    assert "divergences: 0" in out


@pytest.mark.slow
def test_tb_budget_with_own_numbers(written, tmp_path):
    def tb(*opts):
        out = run_example("tb_budget.py", written["posterior"], *opts, cwd=tmp_path)
        m = re.search(r"T_b = ([0-9.]+) \+- ([0-9.]+) K", out)
        return float(m.group(1)), float(m.group(2))

    t0, s0 = tb("--calibration", "0.001", "--sidelobe-fraction", "0", "--sidelobe-rel-error", "0")
    t1, s1 = tb("--calibration", "0.05", "--sidelobe-fraction", "0.02")
    assert abs(t0 - written["t_b_k"]) < 4 * s0  # the input T_b, beam error only
    assert s1 > 5 * s0 and abs(s1 / t1 - 0.05) < 0.01  # the 5 % calibration dominates
    assert t1 / t0 == pytest.approx(1 / (1 - 0.02), rel=0.01)  # f_sl raises T_b by 1/(1-f)


@pytest.mark.slow
def test_joint_fit_of_two_transits(written, tmp_path):
    out = run_example(
        "joint_fit.py", "--scenario", written["dir"] / "small.toml", "--out", tmp_path, cwd=tmp_path
    )
    err = {
        k: float(e) for k, e in re.findall(r"(single|joint): sigma = [0-9.]+ \+- ([0-9.]+)", out)
    }
    assert err["joint"] < 0.85 * err["single"]  # two transits: ~1/sqrt(2) the error
    m = re.search(r"T_b = ([0-9.]+) \+- ([0-9.]+) K  \(Jupiter \(combined\)", out)
    assert m, out
    assert abs(float(m.group(1)) - written["t_b_k"]) < 4 * float(m.group(2))
    assert (tmp_path / "posterior_joint.nc").is_file()


@pytest.mark.slow
def test_model_comparison_finds_the_gaussian_as_good_on_a_gaussian_beam(written, tmp_path):
    out = run_example(
        "model_comparison.py", "--scenario", written["dir"] / "small.toml", cwd=tmp_path
    )
    assert "elpd_loo" in out or "elpd" in out
    lines = out.strip().splitlines()
    equivalent = lines[-2].removeprefix("loo-equivalent: ").split(", ")
    assert "elliptical" in equivalent  # the true model is never worse by LOO
    # the richest LOO-equivalent model is kept (hermite3 when both are equivalent)
    assert lines[-1] == f"selected: {equivalent[-1]}"
    if len(equivalent) > 1:
        assert "elliptical vs hermite3 (reference): agrees" in out
