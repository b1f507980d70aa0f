"""Interrupts and kills of real ``beaminfer`` processes: exit codes and what they leave."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
RUNNER = "import sys\nfrom beaminfer.cli import main\nsys.exit(main(sys.argv[1:]))\n"
#: what ``beaminfer sample`` writes (all of it, or nothing)
PRODUCTS = sorted(
    f"{kind}_elliptical.{ext}"
    for kind, ext in (
        ("fisher", "json"),
        ("fit", "json"),
        ("map_model", "nc"),
        ("posterior", "nc"),
        ("summary", "csv"),
        ("summary", "json"),
    )
)
TINY = ["--chains", "2", "--draws", "100", "--warmup", "100", "--seed", "1", "--quiet"]


def _env(cache: Path | None = None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    if cache is not None:
        env["XDG_CACHE_HOME"] = str(cache)  # a cold cache: NUTS is traced and compiled
    return env


def _start(*args, cache=None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", RUNNER, *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(cache),
    )


def _parts(folder: Path) -> list[Path]:
    return sorted(folder.glob(".*.part")) + sorted(folder.glob("*.part"))


def _dead_pid() -> int:
    """The PID of a process that has exited."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.fixture(scope="module")
def tod(tmp_path_factory) -> Path:
    from helpers import simulate_one

    return simulate_one(MODELS / "paper_jupiter1_elliptical.toml", tmp_path_factory.mktemp("k"))[0]


def _start_marked(*args, cache=None) -> subprocess.Popen:
    """A ``beaminfer`` process that prints its stage markers (``beaminfer-stage: NAME``)."""
    env = _env(cache)
    env["BEAMINFER_STAGE_MARKERS"] = "1"
    return subprocess.Popen(
        [sys.executable, "-c", RUNNER, *map(str, args)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for_stage(proc: subprocess.Popen, stage: str, timeout: float = 300.0) -> list[str]:
    """Read ``proc``'s stderr until the marker of ``stage``; returns the lines read."""
    lines: list[str] = []
    t0 = time.monotonic()
    for line in proc.stderr:
        lines.append(line)
        if line.strip() == f"beaminfer-stage: {stage}":
            return lines
        assert time.monotonic() - t0 < timeout, (stage, lines[-20:])
    raise AssertionError(f"the process ended before stage {stage!r}: {''.join(lines)[-1500:]}")


#: the stages of a cold-cache ``sample`` a signal is sent at: the handlers installed,
#: the arguments parsed (the heavy imports begin), JAX imported, the command started
#: (the MAP fit), NUTS traced and compiled, NUTS running
SAMPLE_STAGES = ("started", "parsed", "imported", "command", "nuts-trace", "nuts-run")


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("stage", SAMPLE_STAGES)
def test_a_signal_at_any_stage_of_sample_exits_cleanly(tod, tmp_path, stage, signum):
    """SIGINT / SIGTERM at each stage of a cold-cache ``sample`` (imports, parsing, the MAP
    fit, NUTS tracing and compilation, sampling): exit 130 / 143 with one line, never a
    traceback or a segfault, and nothing written. The signal is sent when the process
    says it reached the stage, so the test does not depend on the machine's speed."""
    out = tmp_path / "out"
    # long enough that no run can finish before its signal, on any machine
    long_run = ["--chains", "2", "--draws", "50000", "--warmup", "500", "--seed", "1", "--quiet"]
    proc = _start_marked("sample", tod, "--out", out, *long_run, cache=tmp_path / "cache")
    try:
        _wait_for_stage(proc, stage)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    code = {signal.SIGINT: 130, signal.SIGTERM: 143}[signum]
    assert proc.returncode == code, (stage, proc.returncode, err[-1500:])
    said = [ln for ln in err.strip().splitlines() if not ln.startswith("beaminfer-stage:")]
    what = "interrupted" if signum == signal.SIGINT else "terminated"
    assert said[-1].endswith(f"{what}; no half-written file was left (rerun to resume)"), said
    assert "Traceback" not in err, err[-1500:]
    from beaminfer.workflow.rundir import HOUSEKEEPING

    left = (
        sorted(p.name for p in out.iterdir() if p.name not in HOUSEKEEPING) if out.exists() else []
    )
    assert left in ([], PRODUCTS), (stage, left)
    assert _parts(out) == [] if out.exists() else True


def _wait_for_names(folder: Path, proc, n: int, timeout: float = 60.0) -> None:
    """Wait until ``n`` distinct file names (temporaries included) appeared in ``folder``."""
    seen: set = set()
    t0 = time.monotonic()
    while len(seen) < n and proc.poll() is None and time.monotonic() - t0 < timeout:
        if folder.exists():
            seen.update(os.listdir(folder))
        time.sleep(0.005)


@pytest.mark.slow
def test_sigint_to_simulate_is_all_or_nothing(tmp_path):
    """A four-transit simulation interrupted at several moments (in the imports, while the
    first transit is written, while the third is): always exit 130 and no TOD file at all
    (never the transits done before the interrupt), no temporary."""
    for i, names in enumerate((0, 5, 7)):
        out = tmp_path / f"sim{i}"
        proc = _start("simulate", MODELS / "paper_elliptical.toml", "--out", out, "--quiet")
        if names:
            _wait_for_names(out, proc, names)
        else:
            time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, (names, proc.returncode, err[-1500:])
        left = sorted(p.name for p in out.iterdir()) if out.exists() else []
        assert left == [], (names, left)


@pytest.mark.slow
def test_sigkill_leaves_a_temporary_the_next_command_removes(tmp_path):
    """SIGKILL mid-simulation leaves a hidden temporary named after the killed PID; the
    next ``simulate`` into the folder removes it and says so."""
    out = tmp_path / "sim"
    scenario = MODELS / "paper_elliptical.toml"
    proc = _start("simulate", scenario, "--out", out, "--quiet")
    t0 = time.monotonic()
    while not _parts(out) and time.monotonic() - t0 < 60:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    stale = _parts(out)
    assert stale and all(f".{proc.pid}.part" in p.name for p in stale)
    res = subprocess.run(
        [sys.executable, "-c", RUNNER, "simulate", scenario, "--out", out, "--quiet", "--force"],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-1500:]
    assert "removed a temporary file left by a killed process" in res.stderr
    assert _parts(out) == []
    assert len(list(out.glob("*.nc"))) == 4


@pytest.mark.slow
def test_every_command_removes_stale_temporaries_not_live_ones(tod, tmp_path, capsys):
    """A stale ``.<name>.<pid of a dead process>.part`` in the output folder is removed by
    the next simulate, fit, sample and budget; a live writer's is left alone."""
    from beaminfer.cli import main

    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        out = tmp_path / "out"
        out.mkdir()

        def plant():
            stale = out / f".jupiter_1.nc.{_dead_pid()}.part"
            kept = out / f".posterior_elliptical.nc.x1y2z3.{live.pid}.part"
            for p in (stale, kept):
                p.write_text("half")
            return stale, kept

        scenario = MODELS / "paper_jupiter1_elliptical.toml"
        tod_out = out / "jupiter_1.nc"
        commands = [
            ["simulate", scenario, "--out", out, "--quiet"],
            ["fit", tod_out],
            ["sample", tod_out, "--chains", "1", "--draws", "10", "--warmup", "10", "--force"],
            ["budget", out / "posterior_elliptical.nc", "--n-mc", "4096"],
        ]
        for argv in commands:
            stale, kept = plant()
            assert main([str(a) for a in argv]) == 0, argv[0]
            assert not stale.exists(), argv[0]
            assert kept.exists(), argv[0]
            assert stale.name in capsys.readouterr().err
    finally:
        live.kill()
        live.wait()


def test_writer_pid_and_liveness(tmp_path):
    """Temporary names record their writer; only dead writers' temporaries are stale."""
    from beaminfer.formats.files import (
        atomic_path,
        process_alive,
        remove_stale_temporaries,
        writer_pid,
    )

    with atomic_path(tmp_path / "a.json") as tmp:
        assert writer_pid(tmp) == os.getpid()
        assert remove_stale_temporaries(tmp_path) == []  # this process's own: kept
        assert tmp.exists()
    assert writer_pid(tmp_path / ".a.json.123.part") == 123
    assert writer_pid(tmp_path / ".a.json.abc.part") is None
    assert writer_pid(tmp_path / "a.json") is None
    dead = _dead_pid()
    assert process_alive(os.getpid()) and not process_alive(dead)
    legacy = tmp_path / ".b.nc.k3j2h1.part"
    legacy.write_text("x")
    (tmp_path / f".c.nc.{dead}.part").write_text("x")
    assert [p.name for p in remove_stale_temporaries(tmp_path)] == [f".c.nc.{dead}.part"]
    assert legacy.exists()  # no PID: only a caller that holds the folder removes it
    assert remove_stale_temporaries(tmp_path, unnamed=True) == [legacy]


def test_atomic_group_is_all_or_nothing(tmp_path):
    """An error (or an interrupt the check reports) before the renames leaves no file."""
    from beaminfer.formats.files import atomic_group

    paths = [tmp_path / "a.txt", tmp_path / "b.txt"]

    def latch():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), atomic_group(paths, check=latch) as tmps:
        for t in tmps:
            t.write_text("x")
    assert sorted(tmp_path.iterdir()) == []
    with atomic_group(paths) as tmps:
        for t, text in zip(tmps, "AB", strict=True):
            t.write_text(text)
    assert [p.read_text() for p in paths] == ["A", "B"]
    assert _parts(tmp_path) == []


def test_a_signal_after_the_work_ends_the_executable_with_one_line(capsys):
    """A Ctrl-C that comes once the command has finished, while the interpreter shuts
    down, ends ``beaminfer`` with 130 and the one line, not with Python's KeyboardInterrupt
    at exit (a traceback and a process killed by SIGINT, exit -2: what the kill study met
    when a signal's moment fell at the end of a run). A library caller of ``main`` gets its
    own handler back."""
    script = (
        "import os, signal, sys, time\n"
        "from beaminfer.cli import main\n"
        "code = main(['--version'], process=True)\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(10)\n"
        "sys.exit(code)\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=_env(), timeout=120
    )
    assert res.returncode == 130, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr
    assert res.stderr.strip().splitlines()[-1] == (
        "beaminfer: interrupted; no half-written file was left (rerun to resume)"
    )
    from beaminfer.cli import main

    before = signal.getsignal(signal.SIGINT)
    assert main(["--version"]) == 0
    assert signal.getsignal(signal.SIGINT) is before
    assert capsys.readouterr().out.startswith("beaminfer ")
