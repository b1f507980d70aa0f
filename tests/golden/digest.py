"""Digest of the products of every scenario in models/, through the command line.

``python tests/golden/digest.py OUT.json`` simulates every paper scenario, fits its
first transit and samples the default scenario briefly, then writes a JSON digest:
the SHA-256 of every TOD data variable, the MAP values and errors, and the SHA-256
of every posterior variable. ``tests/test_golden.py`` compares a fresh digest with
``values.json``, recorded before the one-way-house restructure (issue 13), so a
change of structure that changes a number fails. A deliberate change of the physics
re-records it with this script and says so in its commit.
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


def _sha(values) -> str:
    arr = np.ascontiguousarray(np.asarray(values))
    return hashlib.sha256(arr.tobytes()).hexdigest()[:20]


def _dataset_digest(path: Path) -> dict[str, str]:
    with xr.open_dataset(path) as ds:
        return {name: _sha(ds[name].values) for name in sorted(ds.data_vars)}


def _cli(argv) -> None:
    from beaminfer.cli import main

    rc = main([str(a) for a in argv])
    if rc != 0:
        raise SystemExit(f"beaminfer {' '.join(map(str, argv))} exited {rc}")


def digest(work: Path) -> dict:
    """Run every scenario through the command line under ``work``; return the digest."""
    out: dict = {"tod": {}, "fit": {}, "posterior": {}}
    for name in sorted(FITS):
        d = work / name
        _cli(["simulate", MODELS / f"{name}.toml", "--out", d, "--force"])
        tods = sorted(d.glob("*.nc"))
        for tod in tods:
            out["tod"][f"{name}/{tod.name}"] = _dataset_digest(tod)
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
    post = xr.open_dataset(d / "s" / "posterior_elliptical.nc", group="posterior")
    out["posterior"][name] = {v: _sha(post[v].values) for v in sorted(post.data_vars)}
    post.close()
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        result = digest(Path(tmp))
    Path(sys.argv[1]).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
