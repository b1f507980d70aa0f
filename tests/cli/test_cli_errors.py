"""Bad scenario input: a one-line error naming the key, exit code 2, nothing written."""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
from types import SimpleNamespace

import pytest
from helpers import MODELS

from beaminfer.cli import main


def _run(tmp_path, text, *extra):
    """``beaminfer simulate`` of the scenario ``text``, in this process (a fresh
    interpreter each would cost more than the check; test_missing_scenario_file runs
    the command as a process): its exit code, stdout and stderr."""
    sc = tmp_path / "s.toml"
    sc.write_text(text)
    out = tmp_path / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["simulate", str(sc), "--out", str(out), "--quiet", *extra])
    return SimpleNamespace(returncode=code, stdout=stdout.getvalue(), stderr=stderr.getvalue()), out


BASE = (MODELS / "paper_saturn1_elliptical.toml").read_text()


@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda t: t.replace("[beam]", "[beam]\nsigma_arcminutes = 3"), "beam.sigma_arcminutes"),
        (
            lambda t: t.replace("sigma_arcmin = 14.01381", "sigma_arcmin = -1.0"),
            "beam.sigma_arcmin",
        ),
        (lambda t: t.replace("alpha_deg = 90.0", "alpha_deg = 190.0"), "scanning.alpha_deg"),
        (lambda t: t.replace('planets = ["saturn"]', 'planets = ["pluto"]'), "pluto"),
        (lambda t: t.replace("r = 1.3", "r = 0.7"), "beam.r"),
        (lambda t: t.replace("[noise]", "[nosie]"), "nosie"),
        (lambda t: t.replace('sampling = "ring"', "sampling = 3"), "scanning.sampling"),
    ],
)
def test_bad_scenarios(tmp_path, edit, needle):
    r, out = _run(tmp_path, edit(BASE))
    assert r.returncode == 2
    assert needle in r.stderr and r.stderr.strip().count("\n") == 0
    assert not out.exists()


def test_missing_scenario_file(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "beaminfer.cli",
            "simulate",
            str(tmp_path / "nope.toml"),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "not found" in r.stderr


def test_existing_output_needs_force(tmp_path):
    r, out = _run(tmp_path, BASE)
    assert r.returncode == 0, r.stderr
    before = (out / "saturn_1.nc").stat().st_mtime_ns
    r2, _ = _run(tmp_path, BASE)
    assert r2.returncode == 2 and "--force" in r2.stderr
    assert (out / "saturn_1.nc").stat().st_mtime_ns == before
    assert not list(out.glob("*.part"))
    r3, _ = _run(tmp_path, BASE, "--force")
    assert r3.returncode == 0


def test_library_names_settings_and_the_cli_names_flags(tmp_path, capsys):
    from beaminfer.cli import main
    from beaminfer.workflow.sample import sample_products
    from beaminfer.workflow.settings import RunSettings, SettingError

    with pytest.raises(SettingError, match=r"^chains must be >= 1, got 0$"):
        sample_products([tmp_path / "none.nc"], "elliptical", tmp_path, chains=0)
    with pytest.raises(SettingError, match=r"^sim_seed must be >= 0, got -1$"):
        RunSettings(sim_seed=-1)
    argv = ["sample", str(tmp_path / "none.nc"), "--warmup", "3"]
    assert main(argv) == 2
    assert "error: --warmup must be >= 10, got 3" in capsys.readouterr().err
    assert main(["run", "--out", str(tmp_path / "r"), "--sim-seed", "-1"]) == 2
    err = capsys.readouterr().err
    assert "error: argument --sim-seed: a seed must be in 0 .. 2**32 - 1" in err
    assert "got -1" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()
