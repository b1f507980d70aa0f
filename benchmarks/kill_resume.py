"""Kill-and-resume study (issue 28): SIGINT and SIGKILL at random moments, then resume.

``python benchmarks/kill_resume.py [--n 20] [--seed 28] [--commands run sample campaign
validate] [--out FILE.json]``

For each command (on the smallest options that still go through every one of its steps:
``run`` simulates, fits, samples, budgets, windows, checks and reports one Jupiter transit;
``sample`` fits and samples one TOD; ``campaign`` simulates and samples a 2-detector focal
plane, one Dask task per detector; ``validate`` runs a 2-member ensemble, one task each):

1. it runs the command once to fill the caches (JAX's compiled programs), then once more,
   uninterrupted, into a reference folder, and times it (T);
2. for each of ``--n`` moments u T (u uniform in [0, 1), seeded; T the latest
   uninterrupted wall time: the reference's, then each rerun from scratch's), it starts
   the command into a fresh folder, sends SIGINT (to the process group, as Ctrl-C in a
   terminal does) or SIGKILL (to the command's process only, as the OOM killer does) at that moment,
   and waits for the process to end;
3. it classifies the folder by reading it: ``absent`` (no folder, or only the lock and
   owner records), ``complete`` (every product the command makes), ``resumable`` (what the
   command resumes from: a run directory's manifest, saved detectors or simulations) or
   ``partial`` (products without a record a rerun could resume from);
4. it reruns the same command into the same folder without ``--force`` and compares the
   products with the reference's: every number of the JSON products (posterior
   summaries, MAP values and errors, budgets, windows, PPC, per-detector and
   per-simulation results), timings excluded, within ``--rtol`` (1e-10: the same seeds on
   the same machine must give the same numbers; simulation, MAP fit and NUTS are
   deterministic given their seeds, so any difference is a resume that read or redid
   something differently).

A trial passes when the folder is absent, complete or resumable, the interrupted process
left with 130 (SIGINT) and its last line says so (no traceback), no process of its group
outlived it (Dask workers), the rerun exits 0 without ``--force``, leaves no temporary
and no lock file, and its products equal the reference's. The script drives the
``beaminfer`` command line only (subprocesses) and reads the products with the standard
library: it does not import beaminfer. It prints one row per trial and writes a JSON
record (version, seeds, moments, outcomes).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
SCENARIO = MODELS / "paper_jupiter1_elliptical.toml"
NUTS = ["--chains", "2", "--draws", "50", "--warmup", "50", "--seed", "1"]
HOUSEKEEPING = {".beaminfer.lock", ".beaminfer-owner.json"}
#: JSON keys whose values are timings, dates or provenance (not results): not compared
SKIP_KEYS = re.compile(
    r"(time|timing|wall|finished|created|updated|git_|command|platform|python|"
    r"^path$|^files$|outputs|source)"
)
#: how the line a SIGINT prints ends
INTERRUPTED = "interrupted; no half-written file was left (rerun to resume)"
#: the steps of a complete ``run`` directory
RUN_STEPS = ("simulate", "sample", "budget", "window", "ppc", "report")
SAMPLE_PRODUCTS = (
    "fisher_elliptical.json",
    "fit_elliptical.json",
    "map_model_elliptical.nc",
    "posterior_elliptical.nc",
    "summary_elliptical.csv",
    "summary_elliptical.json",
)
CAMPAIGN_DETECTORS = ("LFI18S", "LFI18M")
VALIDATE_SIMS = 2


def argv_of(command: str, work: Path, out: Path) -> list[str]:
    """The command line of ``command`` (its smallest options) writing ``out``."""
    if command == "run":
        return ["run", str(SCENARIO), "--out", str(out), *NUTS, "--quiet"]
    if command == "sample":
        return ["sample", str(work / "tod" / "jupiter_1.nc"), "--out", str(out), *NUTS, "--quiet"]
    if command == "campaign":
        return [
            "campaign",
            "lfi",
            "--scenario",
            str(work / "campaign.toml"),
            "--detectors",
            *CAMPAIGN_DETECTORS,
            *NUTS,
            "--batch",
            "1",
            "--workers",
            "1",
            "--dashboard",
            "none",
            "--noise",
            "white",
            "--quiet",
            "--out",
            str(out),
        ]
    if command == "validate":
        return [
            "validate",
            str(SCENARIO),
            "--n-sims",
            str(VALIDATE_SIMS),
            *NUTS,
            "--ranks",
            "9",
            "--batch",
            "1",
            "--workers",
            "1",
            "--dashboard",
            "none",
            "--quiet",
            "--out",
            str(out),
        ]
    raise ValueError(command)


def prepare(work: Path, commands) -> None:
    """The inputs the commands read: a TOD (sample), a one-transit campaign scenario."""
    if "sample" in commands:
        r = _cli(["simulate", str(SCENARIO), "--out", str(work / "tod"), "--quiet"])
        if r.returncode != 0:
            raise RuntimeError(r.stderr)
    text = (MODELS / "lfi_campaign.toml").read_text()
    text = re.sub(r"(?m)^planets = .*$", 'planets = ["jupiter"]', text)
    text = re.sub(r"(?m)^transits = .*$", "transits = [1]", text)
    (work / "campaign.toml").write_text(text)


def _env() -> dict:
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _cli(args, timeout: float = 1800) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "beaminfer.cli", *args],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=timeout,
    )


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - not ours
        return True
    return True


def _end_group(pgid: int, wait_s: float = 15.0) -> bool:
    """Wait up to ``wait_s`` for the processes of group ``pgid`` (this script started it)
    to end, then kill those left. Returns whether any outlived the wait (a Dask worker
    that its dead parent left running)."""
    t0 = time.monotonic()
    while _group_alive(pgid):
        if time.monotonic() - t0 > wait_s:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pgid, signal.SIGKILL)
            return True
        time.sleep(0.2)
    return False


def interrupted(command: str, work: Path, out: Path, at_s: float, signum: int) -> dict:
    """Start ``command`` into ``out``, send ``signum`` after ``at_s`` seconds, wait."""
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "beaminfer.cli", *argv_of(command, work, out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        start_new_session=True,  # its own group: Ctrl-C reaches its Dask workers too
    )
    sent = False
    try:
        proc.wait(timeout=at_s)
    except subprocess.TimeoutExpired:
        sent = True
        if signum == signal.SIGINT:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGKILL)
    try:
        _, err = proc.communicate(timeout=300)
        hung = False
    except subprocess.TimeoutExpired:
        hung = True
        proc.kill()
        _, err = proc.communicate()
    lingered = _end_group(proc.pid)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    return {
        "sent": sent,
        "exit": proc.returncode,
        "hung": hung,
        "lingering_processes": lingered,
        "traceback": "Traceback" in err,
        "last_line": lines[-1][:200] if lines else "",
        "n_lines": len(lines),
        "ended_after_s": round(time.monotonic() - t0, 2),
    }


def _listing(folder: Path) -> list[str]:
    """Every file below ``folder`` but the lock, the owner record and temporaries."""
    if not folder.is_dir():
        return []
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.is_file() and p.name not in HOUSEKEEPING and not p.name.endswith(".part")
    )


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def classify(command: str, folder: Path) -> str:
    """``absent``, ``complete``, ``resumable`` or ``partial``: what ``folder`` holds."""
    files = _listing(folder)
    if not files:
        return "absent"
    have = set(files)
    if command == "run":
        man = _json(folder / "manifest.json")
        if not isinstance(man, dict):
            return "partial"
        steps = man.get("steps", {})
        done = all(s in steps for s in RUN_STEPS) and "last_run_wall_s" in man
        outputs = [n for s in steps.values() for n in s.get("outputs", {})]
        if done and all(n in have for n in outputs):
            return "complete"
        return "resumable"
    if command == "sample":
        if have >= set(SAMPLE_PRODUCTS):
            return "complete"
        # some products, recorded as being written by a writer that is gone: redone
        owner = _json(folder / ".beaminfer-owner.json") or {}
        rec = (owner.get("sample") or {}).get("elliptical") or {}
        return "resumable" if rec and rec.get("outputs") is None else "partial"
    if command == "campaign":
        dets = {f"detectors/{d}.json" for d in CAMPAIGN_DETECTORS}
        if "campaign.json" in have and dets <= have:
            return "complete"
        return "resumable" if any(f.startswith("detectors/") for f in files) else "partial"
    if command == "validate":
        sims = {f"sims/sim_{i:05d}.json" for i in range(VALIDATE_SIMS)}
        final = {"validation.md", "validation.nc", "validation.png"}
        if sims | final <= have:
            return "complete"
        return "resumable" if "ensemble.json" in have else "partial"
    raise ValueError(command)


def products(command: str, folder: Path) -> dict[str, object]:
    """The JSON products compared, by relative name."""
    if command == "run":
        names = [
            "summary_elliptical.json",
            "fit_elliptical.json",
            "fisher_elliptical.json",
            "budget.json",
            "window.json",
            "ppc.json",
        ]
    elif command == "sample":
        names = ["summary_elliptical.json", "fit_elliptical.json", "fisher_elliptical.json"]
    elif command == "campaign":
        names = [f"detectors/{d}.json" for d in CAMPAIGN_DETECTORS] + ["channels.json"]
    else:
        names = [f"sims/sim_{i:05d}.json" for i in range(VALIDATE_SIMS)]
    return {n: _json(folder / n) for n in names}


def _numbers(obj, where: str = ""):
    """Yield ``(path, number)`` for every number (and boolean) of a JSON value."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not SKIP_KEYS.search(str(k)):
                yield from _numbers(v, f"{where}/{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{where}[{i}]")
    elif isinstance(obj, bool):
        yield where, float(obj)
    elif isinstance(obj, int | float):
        yield where, float(obj)


def compare(ref: dict, got: dict, rtol: float) -> dict:
    """Every number of ``got``'s products against ``ref``'s: count, worst, first mismatch."""
    n, worst, first = 0, 0.0, None
    for name, a in ref.items():
        b = got.get(name)
        if b is None:
            return {"n_values": n, "max_rel_diff": math.inf, "mismatch": f"{name} missing"}
        va, vb = dict(_numbers(a, name)), dict(_numbers(b, name))
        if va.keys() != vb.keys():
            odd = sorted(va.keys() ^ vb.keys())[0]
            return {"n_values": n, "max_rel_diff": math.inf, "mismatch": f"{odd} differs"}
        for key, x in va.items():
            y = vb[key]
            n += 1
            if math.isnan(x) and math.isnan(y):
                continue
            d = abs(x - y) / max(abs(x), abs(y), 1e-300) if x != y else 0.0
            worst = max(worst, d)
            if d > rtol and first is None:
                first = f"{key}: {x!r} vs {y!r}"
    return {"n_values": n, "max_rel_diff": worst, "mismatch": first}


def trial(command: str, work: Path, ref: dict, k: int, at_s: float, signum: int, rtol) -> dict:
    """One interrupted run, its folder's class, the rerun and the comparison."""
    out = work / f"{command}_{k:02d}"
    row = {"command": command, "trial": k, "at_s": round(at_s, 2), "signal": signum.name}
    row.update(interrupted(command, work, out, at_s, signum))
    row["parts_left"] = len(list(out.rglob("*.part"))) if out.is_dir() else 0
    row["folder"] = classify(command, out)
    t0 = time.monotonic()
    r = _cli(argv_of(command, work, out))
    row["rerun_s"] = round(time.monotonic() - t0, 2)
    row["rerun_exit"] = r.returncode
    row["rerun_said"] = [
        ln[:160]
        for ln in (r.stdout + r.stderr).splitlines()
        if ln.startswith(("resuming", "restarting", "removing")) or "lock" in ln or "error" in ln
    ][:6]
    row["after_rerun_parts"] = len(list(out.rglob("*.part"))) if out.is_dir() else 0
    row["after_rerun_lock"] = (out / ".beaminfer.lock").exists()
    row.update(compare(ref, products(command, out), rtol) if r.returncode == 0 else {})
    expected_exit = {signal.SIGINT: 130, signal.SIGKILL: -9}[signum]
    problems = []
    if row["folder"] not in ("absent", "complete", "resumable"):
        problems.append(f"folder {row['folder']}")
    if row["sent"] and row["exit"] not in (expected_exit, 0):
        problems.append(f"exit {row['exit']}")
    if signum == signal.SIGINT and row["sent"] and row["exit"] == 130:
        # the interrupt's one line ends stderr (warnings printed before it are the run's)
        if row["traceback"] or not row["last_line"].endswith(INTERRUPTED):
            problems.append(f"not one clean line: {row['last_line']!r}")
        if row["parts_left"]:
            problems.append("temporaries after SIGINT")
    if row["hung"]:
        problems.append("did not end")
    if row["lingering_processes"]:
        problems.append("processes outlived it")
    if r.returncode != 0:
        problems.append(f"rerun exit {r.returncode}: {(r.stderr.strip().splitlines() or [''])[-1]}")
    else:
        if row.get("mismatch"):
            problems.append(f"differs: {row['mismatch']}")
        if row["after_rerun_parts"] or row["after_rerun_lock"]:
            problems.append("temporaries or lock after the rerun")
    row["problems"] = problems
    row["ok"] = not problems
    return row


def study(
    commands,
    n: int,
    seed: int,
    rtol: float,
    work: Path,
    log=print,
    warm_up: bool = True,
    checkpoint=None,
) -> dict:
    """The whole study in ``work``; returns the record (also the test's entry point).

    ``checkpoint(record)``, when given, is called after every trial with the record so far.
    """
    prepare(work, commands)
    rng = random.Random(seed)
    record = {"seed": seed, "n_per_command": n, "rtol": rtol, "warm_up": warm_up, "commands": {}}
    for command in commands:
        if warm_up:  # caches filled (compiled programs, files): T is a warm run's
            r = _cli(argv_of(command, work, work / f"{command}_warm_up"))
            if r.returncode != 0:
                raise RuntimeError(f"{command} (warm-up) failed: {r.stderr[-2000:]}")
        ref_out = work / f"{command}_reference"
        t0 = time.monotonic()
        r = _cli(argv_of(command, work, ref_out))
        wall = time.monotonic() - t0
        if r.returncode != 0:
            raise RuntimeError(f"{command} (uninterrupted) failed: {r.stderr[-2000:]}")
        ref = products(command, ref_out)
        # the moments cover the whole run: a seeded fraction u of the run time T, T the
        # latest uninterrupted wall time (the reference's, then that of each rerun from
        # scratch and of each run that ended before its signal: a machine whose load
        # changes keeps the moments inside the run); signals alternate in a seeded order
        fractions = [rng.random() for _ in range(n)]
        signals = [signal.SIGINT, signal.SIGKILL] * (n // 2 + 1)
        signals = signals[:n]
        rng.shuffle(signals)
        rows = []
        log(f"{command}: uninterrupted {wall:.1f} s wall; {n} trials")
        run_s = wall
        for k, (u, signum) in enumerate(zip(fractions, signals, strict=True)):
            row = trial(command, work, ref, k, u * run_s, signum, rtol)
            row.update({"fraction": round(u, 4), "run_s": round(run_s, 2)})
            if row["folder"] == "absent" and row["rerun_exit"] == 0:
                run_s = row["rerun_s"]
            elif not row["sent"] and row["exit"] == 0:
                run_s = row["ended_after_s"]
            rows.append(row)
            record["commands"][command] = _summary(command, wall, rows)
            if checkpoint is not None:
                checkpoint(record)
            log(
                f"  {command:8s} {k:2d} {signum.name:7s} at {row['at_s']:6.1f} s "
                f"(T {run_s:5.1f} s)  exit {row['exit']!s:4s} "
                f"{row['folder']:9s} rerun {row['rerun_exit']} "
                f"{row.get('n_values', 0):5d} values, max rel diff "
                f"{row.get('max_rel_diff', float('nan')):.1e}  "
                f"{'ok' if row['ok'] else '; '.join(row['problems'])}"
            )
        record["commands"][command] = _summary(command, wall, rows)
    return record


def _summary(command: str, wall: float, rows: list) -> dict:
    return {
        "argv": argv_of(command, Path("WORK"), Path("OUT")),
        "uninterrupted_wall_s": round(wall, 1),
        "trials": rows,
        "counts": {
            c: sum(r["folder"] == c for r in rows)
            for c in ("absent", "complete", "resumable", "partial")
        },
        "n_ok": sum(r["ok"] for r in rows),
    }


def markdown(records) -> str:
    """The docs' table of one or more study records: a row per command."""
    head = (
        "| command | T (s) | trials (SIGINT / SIGKILL) | absent / complete / resumable / "
        "partial | reruns exit 0 | values compared per trial | max rel. diff | trials ok |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- |"
    )
    rows = [head]
    for rec in records:
        for command, v in rec["commands"].items():
            t = v["trials"]
            n_int = sum(r["signal"] == "SIGINT" for r in t)
            c = v["counts"]
            diffs = [r.get("max_rel_diff", math.inf) for r in t]
            values = sorted({r.get("n_values", 0) for r in t})
            rows.append(
                f"| {command} | {v['uninterrupted_wall_s']:.1f} | {len(t)} ({n_int} / "
                f"{len(t) - n_int}) | {c['absent']} / {c['complete']} / {c['resumable']} / "
                f"{c['partial']} | {sum(r['rerun_exit'] == 0 for r in t)} | "
                f"{', '.join(map(str, values))} | {max(diffs):.1g} | {v['n_ok']} |"
            )
    return "\n".join(rows)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("beaminfer")
    except Exception:  # pragma: no cover - not installed: the source tree's
        m = re.search(r'__version__ = "([^"]+)"', (ROOT / "src/beaminfer/__init__.py").read_text())
        return m.group(1) if m else "unknown"


def main(argv=None) -> int:
    """Run the study; print the rows and the totals; optionally write the JSON record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="interrupted runs per command")
    ap.add_argument("--seed", type=int, default=28, help="seed of the moments and signals")
    ap.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance")
    ap.add_argument("--commands", nargs="+", default=["run", "sample", "campaign", "validate"])
    ap.add_argument("--out", default=None, help="write the record as JSON here")
    ap.add_argument("--no-warm-up", action="store_true", help="the caches are warm: no warm-up run")
    ap.add_argument("--table", nargs="+", default=None, help="print the table of these records")
    ap.add_argument(
        "--keep", default=None, help="work in this folder (kept) instead of a temporary"
    )
    args = ap.parse_args(argv)
    if args.table:
        print(markdown([json.loads(Path(f).read_text()) for f in args.table]))
        return 0
    t0 = time.monotonic()
    warm = not args.no_warm_up

    def finish(record: dict) -> dict:
        record.update(_about(args, argv, t0))
        if args.out:
            Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
        return record

    if args.keep:
        work = Path(args.keep)
        work.mkdir(parents=True, exist_ok=True)
        record = study(
            args.commands, args.n, args.seed, args.rtol, work, checkpoint=finish, warm_up=warm
        )
    else:
        with tempfile.TemporaryDirectory() as d:
            record = study(
                args.commands,
                args.n,
                args.seed,
                args.rtol,
                Path(d),
                checkpoint=finish,
                warm_up=warm,
            )
    finish(record)
    totals = {c: f"{v['n_ok']}/{len(v['trials'])} ok" for c, v in record["commands"].items()}
    counts = {c: v["counts"] for c, v in record["commands"].items()}
    print(json.dumps({"totals": totals, "counts": counts}))
    return 0 if all(v["n_ok"] == len(v["trials"]) for v in record["commands"].values()) else 1


def _cpu_model() -> str:
    """The processor's name (Linux: /proc/cpuinfo), else the platform's machine type."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _about(args, argv, t0: float) -> dict:
    """Version, date, machine, wall time and command line of a record."""
    return {
        "beaminfer_version": _version(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{_cpu_model()}, {os.cpu_count()} cores, {platform.platform()}",
        "wall_s": round(time.monotonic() - t0, 1),
        "command": " ".join(["python benchmarks/kill_resume.py", *(argv or sys.argv[1:])]),
    }


if __name__ == "__main__":
    sys.exit(main())
