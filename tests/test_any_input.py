"""Any input (issue 28): every bad input refused at the boundary, before any work, on one
line naming the problem, with nothing written; inputs that used to give a silent wrong
answer (a column in other units, the same TOD twice) give the right one or a refusal.

Classes: units attributes; the same input twice; command-line counts, seeds and bounds;
scenario upper bounds; TOD and generic-ingest columns; detector names; the folder lock
every writing command takes; output folders (a file, unwritable, non-ASCII and spaces);
a full disk; malformed manifests; a signal during ``run``'s simulate step.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import MODELS

from beaminfer.cli import main
from beaminfer.errors import BeamInferError, OutputExistsError, ScenarioError, TODError
from beaminfer.formats.tod import load_transit, load_transits, read_tod, write_tod

SCENARIO = MODELS / "paper_jupiter1_elliptical.toml"
ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    return env


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    """Paper Jupiter I simulated by the command line into a folder with spaces and
    non-ASCII letters (its FITS header and netCDF file must not break on them)."""
    out = tmp_path_factory.mktemp("any") / "sim dir é ü"
    assert main(["simulate", str(SCENARIO), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def tod(sim) -> Path:
    return sim / "jupiter_1.nc"


def _one_line_refusal(capsys, rc, words=(), out=None):
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    if out is not None:
        assert not Path(out).exists() or not any(Path(out).iterdir()), list(Path(out).iterdir())
    return err


# -- non-ASCII and spaces: success ---------------------------------------------------------


def test_a_folder_with_spaces_and_non_ascii_letters_is_written(sim):
    from astropy.io import fits

    assert sorted(p.name for p in sim.iterdir() if not p.name.startswith(".")) == [
        "beam_window_true.csv",
        "beam_window_true.fits",
        "jupiter_1.nc",
    ]
    with fits.open(sim / "beam_window_true.fits") as hdul:
        assert hdul[1].header["LMAX"] > 100


@pytest.mark.parametrize(
    "text", ["/data/é ü/Jupiter 1.nc", "plain", "tab\there", "dash – and 木星", "a" * 200]
)
def test_fits_header_text_is_ascii_and_reversible(text, tmp_path):
    from astropy.io import fits

    from beaminfer.formats.names import header_text

    card = header_text(text)
    assert card.isascii() and card.isprintable()
    hdu = fits.BinTableHDU.from_columns([fits.Column(name="L", format="K", array=[0, 1])])
    hdu.header["INP1"] = card
    hdu.writeto(tmp_path / "w.fits")
    with fits.open(tmp_path / "w.fits") as hdul:
        back = hdul[1].header["INP1"]
    assert back.encode("ascii").decode("unicode_escape") == text


# -- units attributes: converted or refused --------------------------------------------------


@pytest.mark.parametrize(
    ("name", "unit", "factor"),
    [
        ("distance_km", "m", 1e3),
        ("distance_km", "au", 1 / 149_597_870.7),
        ("total_mk", "K", 1e-3),
        ("total_mk", "uK", 1e3),
        ("time_s", "ms", 1e3),
    ],
)
def test_a_column_in_other_units_is_converted(tod, tmp_path, name, unit, factor):
    ref = load_transit(tod)
    ds = read_tod(tod).copy(deep=True)
    ds[name] = (ds[name].dims, ds[name].values * factor, {**ds[name].attrs, "units": unit})
    path = write_tod(ds, tmp_path / "other_units.nc")
    got = load_transit(path)
    np.testing.assert_allclose(got.dist_corr, ref.dist_corr, rtol=1e-12)
    np.testing.assert_allclose(got.obs_mk, ref.obs_mk, rtol=1e-12)
    np.testing.assert_allclose(got.time_s, ref.time_s, rtol=1e-12)


@pytest.mark.parametrize(
    ("name", "unit"), [("distance_km", "furlong"), ("total_mk", "Jy"), ("time_s", "fortnight")]
)
def test_a_column_in_unknown_units_is_refused(tod, tmp_path, capsys, name, unit):
    ds = read_tod(tod).copy(deep=True)
    ds[name].attrs["units"] = unit
    path = write_tod(ds, tmp_path / "bad_units.nc")
    with pytest.raises(TODError, match=f"variable '{name}' has units '{unit}'"):
        load_transit(path)
    out = tmp_path / "out"
    _one_line_refusal(capsys, main(["fit", str(path), "--out", str(out)]), [unit], out)


# -- TOD columns ------------------------------------------------------------------------------


def _shuffle(ds):
    t = ds["time_s"].values.copy()
    t[[10, 11]] = t[[11, 10]]
    ds["time_s"] = ("sample", t)


def _repeat(ds):
    t = ds["time_s"].values.copy()
    t[20] = t[19]
    ds["time_s"] = ("sample", t)


def _zero_distance(ds):
    ds["distance_km"].values[5] = 0.0


def _nan_mean(ds):
    ds.attrs["mean_distance_km"] = float("nan")


def _string_sigma(ds):
    ds.attrs["noise_sigma_mk"] = "0.2"


def _strings(ds):
    ds["total_mk"] = ("sample", np.array(["x"] * ds.sizes["sample"]))


def _two_d(ds):
    ds["distance_km"] = (("sample", "k"), np.ones((ds.sizes["sample"], 2)))


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (_shuffle, "'time_s' must increase strictly: sample 11 goes back"),
        (_repeat, "'time_s' must increase strictly: sample 20 repeats"),
        (_zero_distance, "'distance_km' has 1 values <= 0"),
        (_nan_mean, "'mean_distance_km' must be finite"),
        (_string_sigma, "'noise_sigma_mk' must be a number, got '0.2'"),
        (_strings, "'total_mk' holds"),
        (_two_d, "'distance_km' has dimensions"),
    ],
)
def test_bad_tod_columns_are_refused(tod, change, words):
    ds = read_tod(tod).copy(deep=True)
    change(ds)
    with pytest.raises(TODError, match=None) as exc:
        load_transit(ds)
    assert words in str(exc.value) and "\n" not in str(exc.value)


# -- the same input twice ------------------------------------------------------------------


def test_the_same_tod_twice_is_refused(tod, tmp_path, capsys):
    copy = tmp_path / "copy.nc"
    shutil.copy(tod, copy)
    for pair in ([tod, tod], [tod, copy]):
        with pytest.raises(TODError, match="the same data as"):
            load_transits(pair)
    for cmd, pair, words in (
        ("fit", [tod, copy], "is the same data as"),
        ("sample", [tod, tod], "is the same file as"),
        ("shape", [tod, copy], "is the same data as"),
        ("window", [copy, tod, "--lmax", "800"], "is the same data as"),
        ("budget", [tod, copy], "is the same data as"),
    ):
        out = tmp_path / f"out_{cmd}"
        rc = main([cmd, *map(str, pair), "--out", str(out)])
        _one_line_refusal(capsys, rc, [words, "give each once"], out)


# -- command-line arguments, before any work ----------------------------------------------


ARGS = [
    (["run", "--chains", "0"], "--chains"),
    (["run", "--draws", "-5"], "--draws"),
    (["run", "--warmup", "-1"], "--warmup"),
    (["run", "--seed", str(2**63)], "--seed"),
    (["run", "--sim-seed", str(2**32)], "--sim-seed"),
    (["run", "--chains", "2.5"], "--chains"),
    (["run", "--chains", "many"], "--chains"),
    (["sample", "x.nc", "--seed", "-1"], "--seed"),
    (["simulate", str(SCENARIO), "--seed", "1e30"], "--seed"),
    (["campaign", "--calibration", "-1"], "--calibration"),
    (["campaign", "--calibration", "nan"], "--calibration"),
    (["campaign", "--batch", "0"], "--batch"),
    (["window", "p.nc", "--lmax", "1e8"], "--lmax"),
    (["window", "p.nc", "--lmax", "100000"], "--lmax"),
    (["window", "p.nc", "--lmax", "800", "--sidelobe-fraction", "1.5"], "--sidelobe-fraction"),
    (["import", "generic", "f.nc", "--detector", "d", "--gap-days", "-1"], "--gap-days"),
    (["import", "generic", "f.nc", "--detector", "d", "--gap-days", "0"], "--gap-days"),
    (["validate", str(SCENARIO), "--n-sims", "0"], "--n-sims"),
    (["budget", "p.nc", "--n-mc", "0"], "--n-mc"),
    (["cmb-tod", str(SCENARIO), "--lmax", "1e9"], "--lmax"),
]


@pytest.mark.parametrize(("argv", "flag"), ARGS, ids=[" ".join(a[0][:1] + a[0][-2:]) for a in ARGS])
def test_bad_arguments_are_refused_before_any_work(tmp_path, capsys, argv, flag):
    out = tmp_path / "out"
    rc = main([*argv, "--out", str(out)])
    _one_line_refusal(capsys, rc, [f"argument {flag}"], out)
    assert not out.exists()  # refused while parsing: the folder was never made


# -- scenario bounds ------------------------------------------------------------------------


def _edit(section: str, key: str, value: str) -> str:
    """The paper scenario with ``[section] key = value`` set (added if absent)."""
    out, inside, done = [], False, False
    for ln in SCENARIO.read_text().splitlines():
        if ln.startswith("["):
            if inside and not done:
                out.append(f"{key} = {value}")
                done = True
            inside = ln.strip() == f"[{section}]"
        if inside and ln.split("=")[0].strip() == key:
            out.append(f"{key} = {value}")
            done = True
            continue
        out.append(ln)
    if not done:
        out += ([] if inside else [f"[{section}]"]) + [f"{key} = {value}"]
    return "\n".join(out) + "\n"


@pytest.mark.parametrize(
    ("section", "key", "value", "words"),
    [
        ("systematics", "smearing_oversample", "100000", "smearing_oversample must lie in 1 .. 99"),
        ("noise", "radiometers", "1000000", "noise.radiometers must lie in 1 .. 1000"),
        ("mission", "duration_days", "1e7", "mission.duration_days must lie in"),
        ("scanning", "sample_step_arcmin", "1e-6", "sample_step_arcmin must be >="),
    ],
)
def test_scenario_values_have_sane_upper_bounds(tmp_path, capsys, section, key, value, words):
    from beaminfer.config.scenario import loads

    text = _edit(section, key, value)
    with pytest.raises(ScenarioError, match=None) as exc:
        loads(text, "edited.toml")
    assert words in str(exc.value)
    path = tmp_path / "edited.toml"
    path.write_text(text)
    out = tmp_path / "out"
    _one_line_refusal(capsys, main(["simulate", str(path), "--out", str(out)]), [words], out)


@pytest.mark.parametrize("seed", [2**63, 2**32, -1])
def test_a_scenario_seed_outside_numpys_range_is_refused(seed):
    from beaminfer.config.scenario import loads

    text = SCENARIO.read_text().replace("seed = 20001102", f"seed = {seed}")
    with pytest.raises(ScenarioError, match="seed"):
        loads(text, "edited.toml")


# -- detector names ------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../../x", "/etc/x", "a/b", "..", ".hidden", "", "a\x00b"])
def test_a_detector_name_is_a_name_not_a_path(name):
    from beaminfer.formats.names import inside, safe_name

    with pytest.raises(BeamInferError, match="cannot name a file"):
        safe_name(name, "detector name")
    with pytest.raises(BeamInferError, match="outside the output folder"):
        inside("/tmp/out", "/tmp/out/../x.json")
    assert safe_name("LFI-27M é", "detector name") == "LFI-27M é"


def test_a_focal_plane_detector_named_like_a_path_is_refused(tmp_path):
    from beaminfer.config.focalplane import loads

    text = (
        '[defaults]\nfrequency_ghz = 44.0\n[[detector]]\nname = "../../x"\nchannel = "44"\n'
        "x_star = 0.0\ny_star = 0.0\nsigma_arcmin = 10.0\n"
    )
    with pytest.raises(ScenarioError, match="cannot name a file"):
        loads(text, "fp.toml")


# -- generic ingest ----------------------------------------------------------------------


def _generic_file(path, n=400, **changes):
    """A small generic external TOD (format of docs/ingest.md) with ``changes`` applied:
    a variable ``name=(values, attrs)`` or ``name=None`` (removed), an attribute."""
    import xarray as xr

    from beaminfer.ingest.generic import FORMAT_NAME, FORMAT_VERSION

    t = np.arange(n) * 0.01
    data = {
        "time": (t, {}),
        "theta": (np.full(n, 1.5), {}),
        "phi": (np.linspace(0, 0.1, n), {}),
        "psi": (np.zeros(n), {}),
        "signal": (np.zeros(n), {}),
        "spacecraft_position_km": (np.tile([1.5e8, 0.0, 0.0], (n, 1)), {}),
    }
    attrs = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "detector": "det_a",
        "time_scale": "UTC",
        "time_epoch": "2026-03-01T00:00:00",
        "pointing_frame": "ecliptic",
        "signal_unit": "mK_RJ",
        "noise_sigma": 0.2,
    }
    for k, v in changes.items():
        if k in data or isinstance(v, tuple):
            if v is None:
                data.pop(k)
            else:
                data[k] = v
        elif v is None:
            attrs.pop(k)
        else:
            attrs[k] = v
    variables = {}
    for k, (values, a) in data.items():
        values = np.asarray(values)
        first = "sample" if values.shape[0] == n else f"{k}_sample"  # a wrong length
        dims = (first,) if values.ndim == 1 else (first, f"{k}_dim")
        variables[k] = (dims, values, a)
    xr.Dataset(variables, attrs=attrs).to_netcdf(path, engine="h5netcdf")
    return path


def test_generic_units_attributes_are_converted(tmp_path):
    from beaminfer.ingest.generic import read_generic

    ref = read_generic(_generic_file(tmp_path / "ref.nc"))
    t = np.arange(400) * 10.0  # ms
    pos = np.tile([1.5e11, 0.0, 0.0], (400, 1))  # m
    other = read_generic(
        _generic_file(
            tmp_path / "other.nc",
            time=(t, {"units": "ms"}),
            spacecraft_position_km=(pos, {"units": "m"}),
        )
    )
    np.testing.assert_allclose(other.jd_tdb, ref.jd_tdb, rtol=0, atol=1e-12)
    np.testing.assert_allclose(other.sc_pos_km, ref.sc_pos_km, rtol=1e-12)


def _n(values):
    return (np.asarray(values), {})


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"time": (np.arange(400) * 0.01, {"units": "parsec"})}, "has units 'parsec'"),
        ({"spacecraft_position_km": (np.ones((400, 3)), {"units": "ly"})}, "has units 'ly'"),
        ({"signal": _n(np.zeros(399))}, "'signal' has 399 samples, the others 400"),
        ({"theta": _n(np.ones((400, 2)))}, "'theta' has shape"),
        ({"time": _n(np.r_[0.0, 0.02, 0.01, np.arange(3, 400) * 0.01])}, "must increase"),
        ({"time": _n(np.r_[0.0, 0.0, np.arange(2, 400) * 0.01])}, "repeats"),
        ({"sample_rate_hz": 0.0}, "'sample_rate_hz' must be > 0"),
        ({"sample_rate_hz": "100"}, "'sample_rate_hz' must be a number"),
        ({"noise_sigma": "0.2"}, "'noise_sigma' must be a number"),
        ({"noise_sigma": -1.0}, "'noise_sigma' must be > 0"),
        ({"noise_sigma": None}, "missing attribute 'noise_sigma'"),
        ({"detector": "../../x"}, "cannot name a file"),
        ({"spacecraft_position_km": _n(np.full((400, 3), np.nan))}, "has 1200 NaN/inf values"),
        ({"theta": _n(np.full(400, np.nan))}, "'theta' has 400 NaN/inf values"),
    ],
)
def test_bad_generic_files_are_refused(tmp_path, changes, words):
    from beaminfer.ingest.generic import read_generic

    path = _generic_file(tmp_path / "bad.nc", **changes)
    with pytest.raises(BeamInferError, match=None) as exc:
        read_generic(path)
    assert words in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


# -- the folder lock of every writing command ---------------------------------------------


HOLDER = (
    "import sys, time; from pathlib import Path; from beaminfer.workflow.rundir import DirLock; "
    "lock = DirLock(Path(sys.argv[1])); print('held', flush=True); time.sleep(120)"
)

LOCKED = [
    ["simulate", str(SCENARIO)],
    ["run", str(SCENARIO)],
    ["validate", str(SCENARIO), "--n-sims", "2"],
    ["campaign", "fp.toml"],
    ["window", "p.nc", "--lmax", "800"],
    ["budget", "p.nc"],
    ["sample", "x.nc"],
    ["fit", "x.nc"],
    ["import", "generic", "f.nc", "--detector", "d"],
]


@pytest.fixture
def held(tmp_path):
    """A folder whose lock another process holds."""
    folder = tmp_path / "busy"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(folder)],
        stdout=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        yield folder
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()


def test_every_writing_command_refuses_a_folder_another_writes(held, capsys):
    before = sorted(p.name for p in held.iterdir())
    for argv in LOCKED:
        rc = main([*argv, "--out", str(held)])
        _one_line_refusal(capsys, rc, ["in use by another beaminfer process"])
        assert sorted(p.name for p in held.iterdir()) == before, argv


def test_another_run_of_a_command_in_the_same_folder_is_refused(tmp_path):
    from beaminfer.workflow.rundir import OWNER_NAME, claim_folder

    folder = tmp_path / "o"
    claim_folder(folder, "simulate", {"seed": 1}, force=False).release()  # failed: no record
    assert not folder.exists()  # made and left empty: removed
    folder.mkdir()
    claim_folder(folder, "simulate", {"seed": 1}, force=False).release(succeeded=True)
    (folder / "jupiter_1.nc").write_text("x")
    claim_folder(folder, "simulate", {"seed": 1}, force=False).release()  # the same: resumes
    with pytest.raises(OutputExistsError, match="another simulate run .different seed."):
        claim_folder(folder, "simulate", {"seed": 2}, force=False)
    with pytest.raises(OutputExistsError, match="different scenario, seed"):
        claim_folder(folder, "simulate", {"seed": 2, "scenario": "b"}, force=False)
    claim_folder(folder, "simulate", {"seed": 2}, force=True).release(succeeded=True)
    assert json.loads((folder / OWNER_NAME).read_text())["simulate"] == {"seed": 2}


def test_a_second_simulate_with_another_seed_is_refused(sim, tmp_path, capsys):
    folder = tmp_path / "twice"
    shutil.copytree(sim, folder)
    rc = main(["simulate", str(SCENARIO), "--out", str(folder), "--seed", "7", "--quiet"])
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    _one_line_refusal(capsys, rc, ["holds the output of another simulate run", "seed"])
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


# -- output folders ----------------------------------------------------------------------


def test_out_a_regular_file_or_below_one_is_refused(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    for out, words in ((afile, "is a file, not a folder"), (afile / "sub", "is a file")):
        rc = main(["simulate", str(SCENARIO), "--out", str(out)])
        _one_line_refusal(capsys, rc, [words])
    assert afile.read_text() == "keep me\n"


def test_an_unwritable_out_is_refused(tmp_path, capsys, monkeypatch):
    import beaminfer.workflow.rundir as rundir

    real = os.access
    monkeypatch.setattr(
        rundir.os, "access", lambda p, m: False if str(p).startswith(str(tmp_path)) else real(p, m)
    )
    out = tmp_path / "ro" / "out"
    rc = main(["simulate", str(SCENARIO), "--out", str(out)])
    _one_line_refusal(capsys, rc, ["is not writable"])
    assert not out.exists()


def test_a_nearly_full_disk_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    import beaminfer.workflow.rundir as rundir

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=2**20))
    out = tmp_path / "out"
    _one_line_refusal(
        capsys, main(["simulate", str(SCENARIO), "--out", str(out)]), ["MiB free"], out
    )
    assert rundir.MIN_FREE_BYTES > 2**20


# -- a full disk while writing ----------------------------------------------------------


def test_a_full_disk_while_writing_is_one_line(tmp_path, capsys, monkeypatch):
    import beaminfer.formats.files as files

    def full(path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(files, "_temporary", full)
    out = tmp_path / "fp.toml"
    rc = main(["focalplane", "synth", "--n", "3", "--out", str(out)])
    _one_line_refusal(capsys, rc, ["no space left on the device", "fp.toml"])
    assert not out.exists() and not list(tmp_path.iterdir())


FULL_DISK = """
import errno, os, sys
import h5py
real = h5py.Dataset.__setitem__
def full(self, *a, **k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
h5py.Dataset.__setitem__ = full
from beaminfer.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_a_full_disk_inside_hdf5_ends_without_a_crash(tmp_path):
    out = tmp_path / "full"
    r = subprocess.run(
        [sys.executable, "-c", FULL_DISK, "simulate", str(SCENARIO), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert r.returncode == 2, r.stderr  # not 139: no crash in the HDF5 clean-up
    assert len(lines) == 1 and "no space left on the device" in lines[0], r.stderr
    left = [p.name for p in out.iterdir()] if out.exists() else []
    assert not [n for n in left if n.endswith((".nc", ".part"))], left


# -- malformed manifests ------------------------------------------------------------------


@pytest.mark.parametrize(
    "text", ["{", "[]", '"steps"', '{"steps": 3}', '{"steps": []}', "\x00\x01", ""]
)
def test_a_malformed_manifest_is_one_line(tmp_path, capsys, text):
    from beaminfer.workflow.rundir import RunDir

    folder = tmp_path / "r"
    folder.mkdir()
    (folder / "manifest.json").write_text(text)
    with pytest.raises(BeamInferError, match="not a valid manifest") as exc:
        RunDir(folder, force=False).close()
    assert "\n" not in str(exc.value)
    rc = main(["report", str(folder)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err


# -- a signal during run's simulate step --------------------------------------------------


RUNNER = "import sys; from beaminfer.cli import main; sys.exit(main(sys.argv[1:]))"


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGKILL])
def test_a_signal_in_runs_simulate_step_leaves_a_folder_that_reruns(tmp_path, signum):
    from beaminfer.workflow.rundir import LOCK_NAME, RunDir

    out = tmp_path / "run"
    env = _env()
    env["BEAMINFER_STAGE_MARKERS"] = "1"
    proc = subprocess.Popen(
        [sys.executable, "-c", RUNNER, "run", str(SCENARIO), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if line.strip() == "beaminfer-stage: run-simulate":
            break
    else:
        raise AssertionError("".join(lines)[-2000:])
    proc.send_signal(signum)
    rest = proc.stderr.read()
    rc = proc.wait(timeout=120)
    proc.stderr.close()
    assert rc == (130 if signum == signal.SIGINT else -9), rest
    if signum == signal.SIGINT:
        assert rest.strip().splitlines()[-1].endswith("(rerun to resume)"), rest
    assert (out / "manifest.json").exists() and not (out / LOCK_NAME).exists() or signum == 9
    with RunDir(out, force=False) as rd:  # what the rerun opens: no --force needed
        assert isinstance(rd.manifest.get("steps"), dict)


# -- run: what it needs of its scenario, before the simulation ----------------------------


@pytest.mark.parametrize(
    ("section", "key", "value", "words"),
    [
        ("noise", "white_sigma_mk", "0.0", "needs a noise level > 0"),
        ("budget", "calibration", "-0.5", "[budget]: calibration must be >= 0"),
        ("budget", "n_mc", "0", "[budget]: n_mc"),
        ("budget", "calibraton", "0.01", "unknown key"),
        ("budget", "exclude", '"radius"', "exclude must be a list"),
    ],
)
def test_run_refuses_its_scenario_before_simulating(tmp_path, capsys, section, key, value, words):
    path = tmp_path / "edited.toml"
    path.write_text(_edit(section, key, value))
    out = tmp_path / "out"
    _one_line_refusal(capsys, main(["run", str(path), "--out", str(out)]), [words])
    assert not out.exists()  # refused before the run directory was made


@pytest.mark.slow
def test_window_of_a_posterior_under_a_non_ascii_path(sim, tmp_path):
    """``window`` records its input's path in the FITS header: escaped, never a crash."""
    from astropy.io import fits

    from beaminfer.formats.files import sha256_file
    from beaminfer.formats.names import header_text

    tiny = ["--chains", "2", "--draws", "60", "--warmup", "60", "--quiet"]
    assert main(["sample", str(sim / "jupiter_1.nc"), *tiny, "--out", str(sim)]) == 0
    posterior = sim / "posterior_elliptical.nc"
    out = tmp_path / "fenêtre à l'été"
    assert main(["window", str(posterior), "--lmax", "800", "--out", str(out)]) == 0
    with fits.open(out / "window.fits") as hdul:
        card = hdul[1].header["INP1"]
        assert card.isascii() and "\\xe9" in card
        assert header_text(str(posterior)).endswith(card)  # the path's tail, escaped
        assert hdul[1].header["SHA1"] == sha256_file(posterior)
