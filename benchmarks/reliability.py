"""The bad-input matrix of issue 14: every command fed inputs a user gets wrong.

``python benchmarks/reliability.py [--out docs/reliability_matrix.json]`` builds one
good TOD and posterior of paper Jupiter I, derives bad inputs from them (scenario
edits, damaged TODs, wrong files, bad options), runs each through the command line
in a subprocess, and classifies the outcome:

- ``refused``: exit code 2, one line on stderr, nothing written to the output folder;
- ``traceback``: any other non-zero exit, or a refusal of more than one line;
- ``accepted``: exit code 0 (for a bad input, a silent wrong answer unless the case is
  marked as one that may run with a warning);
- ``left output``: refused but something was written.

It prints the table and the totals that docs/reliability.md quotes. The kill and
concurrency trials are tests (tests/test_kills.py, tests/workflow/test_workflow_*.py).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
BASE = (MODELS / "paper_jupiter1_elliptical.toml").read_text()
TINY = ["--chains", "2", "--draws", "60", "--warmup", "60", "--quiet"]


def _cli(args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "beaminfer.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _scenario(tmp: Path, name: str, text: str | bytes) -> Path:
    p = tmp / f"{name}.toml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def _edit(section: str, key: str, value: str) -> str:
    out, inside, done = [], False, False
    for ln in BASE.splitlines():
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
    if inside and not done:
        out.append(f"{key} = {value}")
    return "\n".join(out) + "\n"


def build_inputs(tmp: Path) -> dict[str, Path]:
    """A good TOD and posterior, and the damaged copies the cases use."""
    from beaminfer.formats.tod import read_tod, write_tod

    good = tmp / "good"
    r = _cli(["simulate", MODELS / "paper_jupiter1_elliptical.toml", "--out", good, "--quiet"], tmp)
    assert r.returncode == 0, r.stderr
    tod = good / "jupiter_1.nc"
    r = _cli(["sample", tod, *TINY, "--out", good], tmp)
    assert r.returncode == 0, r.stderr
    paths = {"tod": tod, "posterior": good / "posterior_elliptical.nc"}
    ds = read_tod(tod)

    def variant(name, change, checksum=True):
        d = ds.copy(deep=True)
        change(d)
        p = tmp / f"{name}.nc"
        if checksum:
            write_tod(d, p, force=True)
        else:
            d.to_netcdf(p, engine="h5netcdf")
        paths[name] = p

    def nan_total(d):
        d["total_mk"].values[100] = np.nan

    def garbage(d):
        d["total_mk"].values[::50][:200] = 1e3

    def all_flagged(d):
        d["flags"].values[:] = 1

    def no_jac(d):
        for k in ("jac_x_d1", "jac_x_d2", "jac_y_d1", "jac_y_d2"):
            del d[k]

    def nan_jac(d):
        d["jac_x_d1"].values[5] = np.nan

    def no_truth(d):
        for k in [a for a in d.attrs if a.startswith("true_")][:2]:
            del d.attrs[k]

    def no_planet(d):
        d["total_mk"].values[:] = d["noise_mk"].values

    def zero_sigma(d):
        d.attrs["noise_sigma_mk"] = 0.0

    def in_units(name, unit, factor):
        def change(d):
            d[name] = (d[name].dims, d[name].values * factor, {**d[name].attrs, "units": unit})

        return change

    def shuffled(d):
        t = d["time_s"].values.copy()
        t[[10, 11]] = t[[11, 10]]
        d["time_s"] = ("sample", t)

    def repeated(d):
        t = d["time_s"].values.copy()
        t[20] = t[19]
        d["time_s"] = ("sample", t)

    def zero_distance(d):
        d["distance_km"].values[3] = 0.0

    def nan_mean_distance(d):
        d.attrs["mean_distance_km"] = float("nan")

    def string_sigma(d):
        d.attrs["noise_sigma_mk"] = "0.17"

    variant("nan_total", nan_total)
    variant("garbage_unsigned", garbage, checksum=False)
    variant("all_flagged", all_flagged)
    variant("no_jac", no_jac)
    variant("nan_jac", nan_jac)
    variant("no_truth", no_truth)
    variant("no_planet", no_planet)
    variant("zero_sigma", zero_sigma)
    variant("distance_m", in_units("distance_km", "m", 1e3))
    variant("total_k", in_units("total_mk", "K", 1e-3))
    variant("time_min", in_units("time_s", "min", 1 / 60))
    variant("distance_furlong", in_units("distance_km", "furlong", 1.0))
    variant("shuffled_time", shuffled)
    variant("repeated_time", repeated)
    variant("zero_distance", zero_distance)
    variant("nan_mean_distance", nan_mean_distance)
    variant("string_sigma", string_sigma)
    copy = tmp / "copy_of_good.nc"
    shutil.copy(tod, copy)
    paths["copy"] = copy
    afile = tmp / "a_regular_file"
    afile.write_text("not a folder\n")
    paths["afile"] = afile
    bad_manifest = tmp / "bad_manifest"
    bad_manifest.mkdir()
    (bad_manifest / "manifest.json").write_text("{ not json")
    paths["bad_manifest"] = bad_manifest
    list_manifest = tmp / "list_manifest"
    list_manifest.mkdir()
    (list_manifest / "manifest.json").write_text("[1, 2]")
    paths["list_manifest"] = list_manifest
    text = tmp / "text.nc"
    text.write_text("not a netCDF file\n")
    paths["text"] = text
    trunc = tmp / "truncated.nc"
    trunc.write_bytes(tod.read_bytes()[: tod.stat().st_size // 3])
    paths["truncated"] = trunc
    edited = tmp / "edited_run"
    shutil.copytree(good, edited)
    paths.update(litebird_variants(tmp))
    return paths


#: The litebird_sim file the import cases start from (tests/data), and its detector.
LBS_FILE = ROOT / "tests" / "data" / "litebird_jupiter.h5"
LBS_DETECTOR = "L1-040_demo"


def litebird_variants(tmp: Path) -> dict[str, Path]:
    """Copies of the litebird_sim sample with NaN spacecraft positions or pointings."""
    import h5py

    out = {}
    for name, dataset in (
        ("lbs_nan_position", "spacecraft_position_km"),
        ("lbs_nan_pointing", "pointing_provider_rot_quaternion"),
    ):
        path = tmp / f"{name}.h5"
        shutil.copy(LBS_FILE, path)
        with h5py.File(path, "a") as f:
            values = f[dataset][()]
            values[4000:4010] = np.nan
            f[dataset][...] = values
        out[name] = path
    return out


def cases(tmp: Path, p: dict[str, Path]):
    """(name, argv builder taking the output folder, may_run) for every bad input."""

    def sim(name, text):
        return lambda out: ["simulate", _scenario(tmp, name, text), "--out", out, "--quiet"]

    yield "scenario: missing file", lambda out: ["simulate", tmp / "nope.toml", "--out", out]
    yield "scenario: binary file", sim("binary", bytes(range(256)))
    yield "scenario: not TOML", sim("nottoml", "[beam\nsigma = 3\n")
    yield "scenario: unknown table", sim("unktab", BASE + "\n[validate]\nn = 3\n")
    yield "scenario: unknown key", sim("unkkey", _edit("beam", "sigma_arcminutes", "3.0"))
    yield "scenario: string for a number", sim("str", _edit("beam", "sigma_arcmin", '"14"'))
    yield "scenario: negative sigma", sim("negsig", _edit("beam", "sigma_arcmin", "-1.0"))
    yield "scenario: nan sigma", sim("nansig", _edit("beam", "sigma_arcmin", "nan"))
    yield "scenario: r < 1", sim("r", _edit("beam", "r", "0.7"))
    yield "scenario: alpha 190", sim("alpha", _edit("scanning", "alpha_deg", "190.0"))
    yield "scenario: unknown planet", sim("pluto", _edit("targets", "planets", '["pluto"]'))
    yield "scenario: t_b_k boolean", sim("tbool", _edit("targets", "t_b_k", "{ jupiter = true }"))
    yield "scenario: transits [true]", sim("trbool", _edit("targets", "transits", "[true]"))
    yield "scenario: transits []", sim("trempty", _edit("targets", "transits", "[]"))
    yield "scenario: transit 9", sim("tr9", _edit("targets", "transits", "[9]"))
    yield "scenario: spin 1e-9 rpm", sim("spin", _edit("scanning", "spin_rate_rpm", "1e-9"))
    yield "scenario: beam wider than patch", sim("wide", _edit("beam", "sigma_arcmin", "300.0"))
    yield "scenario: window cuts the transit", sim("cut", _edit("mission", "duration_days", "30.0"))
    yield "scenario: zero duration", sim("dur0", _edit("mission", "duration_days", "0.0"))
    yield "scenario: bad date", sim("date", _edit("mission", "start", '"yesterday"'))
    yield "scenario: noise slope 3", sim("slope", _edit("noise", "slope", "3.0"))

    def fit(key, *opt):
        return lambda out: ["fit", p[key], *opt, "--out", out]

    yield "fit: missing TOD", lambda out: ["fit", tmp / "nope.nc", "--out", out]
    yield "fit: text file as TOD", fit("text")
    yield "fit: truncated TOD", fit("truncated")
    yield "fit: posterior as TOD", fit("posterior")
    yield "fit: NaN in total_mk", fit("nan_total")
    yield "fit: garbage values, stale checksum", fit("garbage_unsigned")
    yield "fit: every sample flagged", fit("all_flagged")
    yield "fit: --pointing without jac_*", fit("no_jac", "--pointing")
    yield "fit: NaN jac_* with --pointing", fit("nan_jac", "--pointing")
    yield "fit: no planet in the data", fit("no_planet")
    yield "fit: noise_sigma_mk = 0", fit("zero_sigma")
    yield "fit: unknown model", fit("tod", "--model", "hexagonal")
    yield (
        "sample: every sample flagged",
        lambda out: [
            "sample",
            p["all_flagged"],
            *TINY,
            "--out",
            out,
        ],
    )
    yield "sample: draws 0", lambda out: ["sample", p["tod"], "--draws", "0", "--out", out]
    yield "sample: chains -1", lambda out: ["sample", p["tod"], "--chains", "-1", "--out", out]

    def bud(*a):
        return lambda out: ["budget", *a, "--out", out]

    yield "budget: TOD as posterior", bud(p["tod"])
    yield "budget: missing posterior", bud(tmp / "nope.nc")
    yield "budget: truncated posterior", bud(p["truncated"])
    yield "budget: calibration -0.1", bud(p["posterior"], "--calibration", "-0.1")
    yield "budget: f_sl 1.5", bud(p["posterior"], "--sidelobe-fraction", "1.5")
    yield (
        "window: TOD as posterior",
        lambda out: [
            "window",
            p["tod"],
            "--lmax",
            "800",
            "--out",
            out,
        ],
    )
    yield "window: lmax 1", lambda out: ["window", p["posterior"], "--lmax", "1", "--out", out]
    yield "shape: missing TOD", lambda out: ["shape", tmp / "nope.nc", "--out", out]
    yield "shape: text file", lambda out: ["shape", p["text"], "--out", out]
    yield "report: not a run directory", lambda out: ["report", tmp / "good"]
    yield "report: missing directory", lambda out: ["report", tmp / "nodir"]
    yield (
        "validate: bad scheduler",
        lambda out: [
            "validate",
            MODELS / "paper_jupiter1_elliptical.toml",
            "--mode",
            "sbc",
            "--n-sims",
            "2",
            "--scheduler",
            "nonsense",
            "--out",
            out,
        ],
    )
    # issue 28: units, repeated inputs, columns, counts, seeds, bounds, folders, manifests
    yield "fit: distance_km units furlong", fit("distance_furlong")
    yield "fit: shuffled time_s", fit("shuffled_time", "--noise", "correlated")
    yield "fit: repeated time_s", fit("repeated_time", "--noise", "correlated")
    yield "fit: a distance of 0", fit("zero_distance")
    yield "fit: NaN mean distance", fit("nan_mean_distance")
    yield "fit: noise level a string", fit("string_sigma")
    yield "fit: the same TOD twice", lambda out: ["fit", p["tod"], p["tod"], "--out", out]
    yield "fit: a copy of the TOD with it", lambda out: ["fit", p["tod"], p["copy"], "--out", out]
    yield "sample: the same TOD twice", lambda out: ["sample", p["tod"], p["copy"], "--out", out]
    yield (
        "window: the same posterior twice",
        lambda out: ["window", p["posterior"], p["posterior"], "--lmax", "800", "--out", out],
    )
    yield "run: --chains 0", lambda out: ["run", "--chains", "0", "--out", out]
    yield "run: --draws -5", lambda out: ["run", "--draws", "-5", "--out", out]
    yield "run: --seed 2**63", lambda out: ["run", "--seed", str(2**63), "--out", out]
    yield "run: --sim-seed 2**32", lambda out: ["run", "--sim-seed", str(2**32), "--out", out]
    yield (
        "run: noise 0",
        lambda out: [
            "run",
            _scenario(tmp, "noise0", _edit("noise", "white_sigma_mk", "0.0")),
            "--out",
            out,
        ],
    )
    yield (
        "run: bad [budget] key",
        lambda out: [
            "run",
            _scenario(tmp, "budkey", BASE + "\n[budget]\ncalibraton = 0.01\n"),
            "--out",
            out,
        ],
    )
    yield (
        "run: [budget] n_mc 0",
        lambda out: [
            "run",
            _scenario(tmp, "budnmc", BASE + "\n[budget]\nn_mc = 0\n"),
            "--out",
            out,
        ],
    )
    yield (
        "campaign: --calibration -1",
        lambda out: ["campaign", "lfi", "--calibration", "-1", "--out", out],
    )
    yield (
        "window: --lmax 1e8",
        lambda out: ["window", p["posterior"], "--lmax", "1e8", "--out", out],
    )
    yield (
        "import: --gap-days -1",
        lambda out: [
            "import",
            "generic",
            p["tod"],
            "--detector",
            "d",
            "--gap-days",
            "-1",
            "--out",
            out,
        ],
    )
    yield (
        "simulate: --seed 2**63",
        lambda out: [
            "simulate",
            MODELS / "paper_jupiter1_elliptical.toml",
            "--seed",
            str(2**63),
            "--out",
            out,
        ],
    )
    yield "scenario: seed 2**63", sim("seed63", BASE.replace("seed = 20001102", f"seed = {2**63}"))
    yield (
        "scenario: smearing_oversample 100000",
        sim("oversample", _edit("systematics", "smearing_oversample", "100000")),
    )
    yield "scenario: radiometers 1e6", sim("radiom", _edit("noise", "radiometers", "1000000"))
    yield (
        "simulate: --out a regular file",
        lambda out: ["simulate", MODELS / "paper_jupiter1_elliptical.toml", "--out", p["afile"]],
    )
    yield (
        "simulate: --out below a regular file",
        lambda out: [
            "simulate",
            MODELS / "paper_jupiter1_elliptical.toml",
            "--out",
            p["afile"] / "sub",
        ],
    )
    yield (
        "simulate: another seed into a simulate folder",
        lambda out: [
            "simulate",
            MODELS / "paper_jupiter1_elliptical.toml",
            "--seed",
            "7",
            "--out",
            tmp / "good",
        ],
    )
    yield "report: manifest.json not JSON", lambda out: ["report", p["bad_manifest"]]
    yield "report: manifest.json a list", lambda out: ["report", p["list_manifest"]]
    yield (
        "validate: n-sims 0",
        lambda out: [
            "validate",
            MODELS / "paper_jupiter1_elliptical.toml",
            "--n-sims",
            "0",
            "--out",
            out,
        ],
    )

    def lbs(key, *opt):
        return lambda out: [
            "import",
            "litebird",
            p[key],
            "--detector",
            LBS_DETECTOR,
            *opt,
            "--out",
            out,
        ]

    p["lbs"] = LBS_FILE
    yield "import: --gap-days 1e-9 (below two sample steps)", lbs("lbs", "--gap-days", "1e-9")
    yield "import: --gap-days 1e-5 (below two sample steps)", lbs("lbs", "--gap-days", "1e-5")
    yield "import litebird: NaN spacecraft positions", lbs("lbs_nan_position")
    yield "import litebird: NaN pointing quaternions", lbs("lbs_nan_pointing")
    yield (
        "window: --lmax 3e6 (beyond the memory)",
        lambda out: ["window", p["posterior"], "--lmax", "3000000", "--out", out],
    )


#: Inputs that are not wrong, only in other units: the fit must equal the good TOD's.
SAME_ANSWER = {
    "fit: distance_km in m": "distance_m",
    "fit: total_mk in K": "total_k",
    "fit: time_s in min": "time_min",
}

#: A process that holds a folder's lock (another command writing it).
HOLDER = (
    "import sys, time; from pathlib import Path; from beaminfer.workflow.rundir import DirLock; "
    "lock = DirLock(Path(sys.argv[1])); print('held', flush=True); time.sleep(600)"
)
#: Commands run against a folder another process is writing.
LOCKED = (
    ("simulate", MODELS / "paper_jupiter1_elliptical.toml"),
    ("run",),
    ("validate", MODELS / "paper_jupiter1_elliptical.toml", "--n-sims", "2"),
    ("campaign", "lfi"),
    ("window", "p.nc", "--lmax", "800"),
    ("budget", "p.nc"),
    ("sample", "x.nc"),
)


def same_answer_rows(tmp: Path, p: dict[str, Path]) -> list[dict]:
    """Fit the good TOD and each :data:`SAME_ANSWER` copy; equal tables: ``converted``."""
    ref = tmp / "fit_ref"
    r = _cli(["fit", p["tod"], "--out", ref], tmp)
    assert r.returncode == 0, r.stderr
    table = json.loads((ref / "fit_elliptical.json").read_text())["table"]
    rows = []
    for name, key in SAME_ANSWER.items():
        out = tmp / f"fit_{key}"
        r = _cli(["fit", p[key], "--out", out], tmp)
        got = out / "fit_elliptical.json"
        same = r.returncode == 0 and json.loads(got.read_text())["table"] == table
        outcome = "converted" if same else ("silent wrong" if r.returncode == 0 else "traceback")
        rows.append({"case": name, "outcome": outcome, "exit": r.returncode, "message": ""})
    return rows


def locked_rows(tmp: Path) -> list[dict]:
    """Each :data:`LOCKED` command against a folder another process holds."""
    folder = tmp / "busy"
    rows = []
    with subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(folder)], stdout=subprocess.PIPE, text=True
    ) as holder:
        assert holder.stdout.readline().strip() == "held"
        try:
            for argv in LOCKED:
                before = sorted(q.name for q in folder.iterdir())
                r = _cli([*argv, "--out", folder], tmp)
                after = sorted(q.name for q in folder.iterdir())
                outcome = classify(r, tmp / "nothing")
                if outcome == "refused" and after != before:
                    outcome = "left output"
                last = (r.stderr.strip().splitlines() or [""])[-1][:150]
                case = f"{argv[0]}: a folder another process writes"
                rows.append(
                    {"case": case, "outcome": outcome, "exit": r.returncode, "message": last}
                )
        finally:
            holder.kill()
    return rows


def classify(r: subprocess.CompletedProcess, out: Path) -> str:
    """The outcome class of one case (see the module docstring)."""
    wrote = out.exists() and any(out.iterdir())
    if r.returncode == 0:
        return "accepted"
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    # argparse refuses an option with its usage line above the one error line
    clean = len(lines) == 1 or (len(lines) >= 2 and lines[0].startswith("usage:"))
    if r.returncode == 2 and clean and "error:" in lines[-1]:
        return "left output" if wrote else "refused"
    return "traceback"


def main(argv=None) -> int:
    """Run the matrix; print the table and the totals; optionally write them as JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    ap.add_argument(
        "--only", nargs="+", default=None, help="run only the cases whose name holds one of these"
    )
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        paths = build_inputs(tmp)
        for i, (name, argv_of) in enumerate(cases(tmp, paths)):
            if args.only and not any(text in name for text in args.only):
                continue
            out = tmp / f"out{i}"
            r = _cli(argv_of(out), tmp)
            outcome = classify(r, out)
            last = (r.stderr.strip().splitlines() or [""])[-1][:150]
            rows.append({"case": name, "outcome": outcome, "exit": r.returncode, "message": last})
            print(f"{outcome:12s} {r.returncode:3d}  {name:40s} {last}", flush=True)
        extra = [] if args.only else [*same_answer_rows(tmp, paths), *locked_rows(tmp)]
        for row in extra:
            rows.append(row)
            print(f"{row['outcome']:12s} {row['exit']:3d}  {row['case']:40s} {row['message']}")
    totals = {k: sum(r["outcome"] == k for r in rows) for k in ("refused", "accepted")}
    totals["traceback"] = sum(r["outcome"] == "traceback" for r in rows)
    totals["left output"] = sum(r["outcome"] == "left output" for r in rows)
    totals["converted (same answer)"] = sum(r["outcome"] == "converted" for r in rows)
    totals["silent wrong"] = sum(r["outcome"] == "silent wrong" for r in rows)
    totals["inputs tried"] = len(rows)
    from beaminfer import __version__

    record = {
        "only": args.only,
        "beaminfer_version": __version__,
        "date": time.strftime("%Y-%m-%d"),
        "wall_s": round(time.perf_counter() - t0, 1),
        "totals": totals,
        "rows": rows,
    }
    print(json.dumps(totals))
    if args.out:
        Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
