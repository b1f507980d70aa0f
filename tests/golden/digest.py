"""Golden values of the products of every scenario in models/, through the command line.

``python tests/golden/digest.py OUT.json`` simulates every paper scenario, fits its
first transit and samples the default scenario briefly, then writes the values:

- every TOD data variable as numbers (:func:`array_record`): shape, the array's scale
  ``max|x|``, mean, standard deviation, minimum, maximum and the values at 17 fixed
  positions, with its SHA-256 kept only as a hint;
- the MAP values, errors, chi2 and degrees of freedom of every fit;
- every posterior variable's mean and standard deviation with their Monte Carlo
  standard errors (:func:`posterior_record`), and its SHA-256 as a hint.

``tests/test_golden.py`` compares fresh values with ``values.json`` with stated
tolerances (:data:`TOLERANCES`): bitwise digests of floating-point arrays depend on
the CPU (vector width, FMA) and on library builds, so they never decide. The values
were first recorded before the one-way-house restructure (issue 13); they were
re-recorded as numbers (issue 28) on a machine whose digests equalled the recorded
ones, so the numbers are those. A deliberate change of the physics re-records them
with this script and says so in its commit.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "models"

#: scenario -> fit options of its first transit
FITS = {
    "paper_elliptical": ["--model", "elliptical"],
    "paper_circular": ["--model", "circular"],
    "paper_jupiter1_elliptical": ["--model", "elliptical"],
    "paper_jupiter1_circular": ["--model", "circular"],
    "paper_pointing_error": ["--model", "elliptical", "--pointing"],
    "paper_smearing": ["--model", "elliptical", "--smearing"],
    "paper_alpha85_baseline": ["--model", "elliptical"],
    "paper_realistic_alpha80": ["--model", "circular"],
    "paper_saturn1_elliptical": ["--model", "elliptical"],
}
SAMPLE = ("paper_jupiter1_elliptical", ["--chains", "2", "--draws", "60", "--warmup", "60"])

#: The tolerances ``tests/test_golden.py`` applies, stated once.
TOLERANCES = {
    # the simulator's deterministic arrays: relative to the array's scale max|x|
    "tod_rtol": 1e-10,
    # MAP values: a small fraction of their Hessian error (the optimiser stops at its
    # tolerance, which a last-bit difference of the data can move); errors, chi2, DOF
    "fit_value_in_errors": 1e-3,
    "fit_rtol": 1e-6,
    # posterior summaries: within this many combined Monte Carlo standard errors
    "posterior_mcse": 5.0,
}

#: How many evenly spaced positions of each array are recorded (plus its argmax).
N_SAMPLES = 16


def sha(values) -> str:
    """The first 20 hex digits of the SHA-256 of an array's bytes (a hint, not a test)."""
    arr = np.ascontiguousarray(np.asarray(values))
    return hashlib.sha256(arr.tobytes()).hexdigest()[:20]


def array_record(values) -> dict:
    """An array as numbers a tolerance can be applied to.

    Parameters
    ----------
    values : array_like
        A TOD data variable.

    Returns
    -------
    dict
        ``shape``, ``scale`` = max |x| over the finite values, ``mean``, ``std``, ``min``,
        ``max``, ``samples`` (flat index -> value at :data:`N_SAMPLES` evenly spaced
        positions and the argmax of |x|) and ``sha256`` (the hint).
    """
    arr = np.asarray(values, dtype=float)
    flat = arr.ravel()
    finite = flat[np.isfinite(flat)]
    rec: dict = {"shape": list(arr.shape), "sha256": sha(values)}
    if finite.size == 0:
        rec.update(scale=0.0, samples={})
        return rec
    idx = np.unique(np.linspace(0, flat.size - 1, N_SAMPLES).astype(int))
    idx = np.unique(np.append(idx, int(np.nanargmax(np.abs(flat)))))
    rec.update(
        scale=float(np.max(np.abs(finite))),
        mean=float(np.mean(finite)),
        std=float(np.std(finite)),
        min=float(np.min(finite)),
        max=float(np.max(finite)),
        samples={str(int(i)): float(flat[i]) for i in idx},
    )
    return rec


def posterior_record(draws) -> dict:
    """A posterior variable's summary with its Monte Carlo standard errors.

    Parameters
    ----------
    draws : xarray.DataArray
        The variable's draws, dimensions ``(chain, draw, ...)``.

    Returns
    -------
    dict
        Per element (flattened): ``mean``, ``sd``, ``mcse_mean``, ``mcse_sd`` (ArviZ's
        effective-sample-size estimates) and ``sha256`` (the hint).
    """
    import arviz as az

    ds = draws.to_dataset(name="v")
    mean = np.atleast_1d(ds["v"].mean(("chain", "draw")).values).ravel()
    sd = np.atleast_1d(ds["v"].std(("chain", "draw")).values).ravel()
    mcse_mean = np.atleast_1d(az.mcse(ds, method="mean")["v"].values).ravel()
    mcse_sd = np.atleast_1d(az.mcse(ds, method="sd")["v"].values).ravel()
    return {
        "mean": mean.tolist(),
        "sd": sd.tolist(),
        "mcse_mean": mcse_mean.tolist(),
        "mcse_sd": mcse_sd.tolist(),
        "sha256": sha(draws.values),
    }


def _dataset_record(path: Path) -> dict[str, dict]:
    with xr.open_dataset(path) as ds:
        return {name: array_record(ds[name].values) for name in sorted(ds.data_vars)}


def _cli(argv) -> None:
    from beaminfer.cli import main

    rc = main([str(a) for a in argv])
    if rc != 0:
        raise SystemExit(f"beaminfer {' '.join(map(str, argv))} exited {rc}")


def digest(work: Path) -> dict:
    """Run every scenario through the command line under ``work``; return the values."""
    out: dict = {"tolerances": TOLERANCES, "tod": {}, "fit": {}, "posterior": {}}
    for name in sorted(FITS):
        d = work / name
        _cli(["simulate", MODELS / f"{name}.toml", "--out", d, "--force"])
        tods = sorted(d.glob("*.nc"))
        for tod in tods:
            out["tod"][f"{name}/{tod.name}"] = _dataset_record(tod)
        _cli(["fit", tods[0], *FITS[name], "--out", d, "--force"])
        for fit in sorted(d.glob("fit_*.json")):
            rec = json.loads(fit.read_text())
            out["fit"][f"{name}/{fit.name}"] = {
                k: rec[k] for k in ("params", "natural", "chi2", "dof")
            }
    name, opts = SAMPLE
    d = work / name
    tod = sorted(d.glob("*.nc"))[0]
    _cli(["sample", tod, "--model", "elliptical", *opts, "--quiet", "--out", d / "s", "--force"])
    with xr.open_dataset(d / "s" / "posterior_elliptical.nc", group="posterior") as post:
        out["posterior"][name] = {v: posterior_record(post[v]) for v in sorted(post.data_vars)}
    return out


def _close(got, want, rtol: float, atol: float) -> bool:
    got, want = np.asarray(got, float), np.asarray(want, float)
    return got.shape == want.shape and bool(
        np.all(np.abs(got - want) <= atol + rtol * np.abs(want))
    )


def _hint(got: dict, want: dict) -> str:
    same = got.get("sha256") == want.get("sha256")
    return " (bitwise digest equal)" if same else " (bitwise digest differs too: a hint only)"


def compare_array(where: str, got: dict, want: dict, rtol: float) -> list[str]:
    """Differences of two :func:`array_record` beyond ``rtol`` of the array's scale."""
    if got["shape"] != want["shape"]:
        return [f"{where}: shape {got['shape']} != {want['shape']}"]
    atol = rtol * want["scale"]
    bad = []
    for key in ("scale", "mean", "std", "min", "max"):
        if key in want and not _close(got.get(key, np.nan), want[key], rtol, atol):
            bad.append(f"{where}: {key} {got.get(key)!r} != {want[key]!r} (rtol {rtol:g} of scale)")
    for i, value in want.get("samples", {}).items():
        if not _close(got["samples"].get(i, np.nan), value, rtol, atol):
            bad.append(f"{where}: [{i}] {got['samples'].get(i)!r} != {value!r}")
    return [b + _hint(got, want) for b in bad]


def compare_fit(where: str, got: dict, want: dict, tol: dict) -> list[str]:
    """Differences of two fit records: values in errors, errors, chi2 and DOF relative."""
    bad = []
    if sorted(got["params"]) != sorted(want["params"]):
        return [f"{where}: parameters {sorted(got['params'])} != {sorted(want['params'])}"]
    for name, rec in want["params"].items():
        g = got["params"][name]
        err = np.abs(np.asarray(rec["error"], float))
        if not _close(g["value"], rec["value"], 0.0, tol["fit_value_in_errors"] * err.min()):
            bad.append(f"{where}: {name} = {g['value']!r}, recorded {rec['value']!r} +- {err}")
        if not _close(g["error"], rec["error"], tol["fit_rtol"], 0.0):
            bad.append(f"{where}: error of {name} {g['error']!r} != {rec['error']!r}")
    for key in ("chi2", "dof"):
        if not _close(got[key], want[key], tol["fit_rtol"], 0.0):
            bad.append(f"{where}: {key} {got[key]!r} != {want[key]!r}")
    return bad


def compare_posterior(where: str, got: dict, want: dict, n_mcse: float) -> list[str]:
    """Posterior means and sds that differ by more than ``n_mcse`` combined MC errors."""
    bad = []
    for stat in ("mean", "sd"):
        g, w = np.asarray(got[stat]), np.asarray(want[stat])
        se = np.hypot(got[f"mcse_{stat}"], want[f"mcse_{stat}"])
        if g.shape != w.shape or np.any(np.abs(g - w) > n_mcse * se):
            bad.append(
                f"{where}: posterior {stat} {g.tolist()} != {w.tolist()} beyond {n_mcse:g} "
                f"combined MCSE ({se.tolist()})" + _hint(got, want)
            )
    return bad


def compare(got: dict, want: dict) -> list[str]:
    """Every difference of fresh values ``got`` from the recorded ``want`` beyond the
    recorded tolerances; an empty list when they agree."""
    tol = want["tolerances"]
    bad = []
    for section in ("tod", "fit", "posterior"):
        if sorted(got[section]) != sorted(want[section]):
            bad.append(f"{section}: {sorted(got[section])} != {sorted(want[section])}")
    for key in sorted(set(got["tod"]) & set(want["tod"])):
        g, w = got["tod"][key], want["tod"][key]
        if sorted(g) != sorted(w):
            bad.append(f"{key}: variables {sorted(g)} != {sorted(w)}")
            continue
        for var in w:
            bad += compare_array(f"{key}:{var}", g[var], w[var], tol["tod_rtol"])
    for key in sorted(set(got["fit"]) & set(want["fit"])):
        bad += compare_fit(key, got["fit"][key], want["fit"][key], tol)
    for key in sorted(set(got["posterior"]) & set(want["posterior"])):
        g, w = got["posterior"][key], want["posterior"][key]
        for var in sorted(set(g) & set(w)):
            bad += compare_posterior(f"{key}:{var}", g[var], w[var], tol["posterior_mcse"])
    return bad


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        result = digest(Path(tmp))
    Path(sys.argv[1]).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
