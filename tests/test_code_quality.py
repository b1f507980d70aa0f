"""The code's own rules, checked by the test command: ruff (with numpy-style docstrings on
every public function and class), the import-linter contracts (imports only go down:
formats < config < geometry < instrument < beams < simulate | studies < ingest < infer <
products < report < workflow < cli; the report free of the sampler, the orchestration and
Dask; the posterior products layered; the forward studies independent) and the beam
registry owning the model kinds."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    path = str(exe) if exe.exists() else shutil.which(name)
    assert path, f"{name} is not installed (it is in the [test] extra)"
    return path


def test_ruff_passes():
    res = subprocess.run(
        [_tool("ruff"), "check", "src", "tests", "benchmarks", "scripts", "examples"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]


def test_imports_only_go_down_the_layers():
    res = subprocess.run(
        [_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    # every contract of pyproject.toml ran and none broke
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text())
    n = len(doc["tool"]["importlinter"]["contracts"])
    assert n >= 5 and f"{n} kept, 0 broken" in res.stdout


#: Spellings of the model-kind grammar and of the kind lists, allowed only in the registry.
_KIND_LITERALS = (
    re.compile(r"hermite\(\\d"),  # a regex of the grammar, hermite(\d+)w?
    re.compile(r'f"hermite\{'),  # a kind built by hand, f"hermite{n}"
    re.compile(r"""["']hermite[0-9]w?["']"""),  # a kind named as a literal
    re.compile(r"""(choices=|in |= )\(["']elliptical["'], ["']circular["']"""),  # kinds listed
)


def test_model_kinds_are_spelled_only_in_the_registry():
    """The kinds and the ``hermite<n>[w]`` grammar appear in beams/registry.py alone."""
    registry = ROOT / "src" / "beaminfer" / "beams" / "registry.py"
    assert any(p.search(registry.read_text()) for p in _KIND_LITERALS[:2])
    found = []
    for path in sorted((ROOT / "src" / "beaminfer").rglob("*.py")):
        if path == registry:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if any(p.search(code) for p in _KIND_LITERALS):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, "model kinds spelled outside beams/registry.py:\n" + "\n".join(found)


def test_command_modules_are_thin():
    """Each command module only parses arguments and calls the library (about 80 lines)."""
    long = {}
    for path in sorted((ROOT / "src" / "beaminfer" / "cli").glob("*.py")):
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
        if len(lines) > 80:
            long[path.name] = len(lines)
    assert not long, f"command modules over 80 non-blank lines: {long}"


def test_no_global_state_changed_on_import():
    """Importing every module leaves JAX in float32 and matplotlib's backend unset."""
    code = (
        "import importlib, pkgutil, sys, beaminfer\n"
        "names = [m.name for m in pkgutil.walk_packages(beaminfer.__path__, 'beaminfer.')\n"
        "         if not m.name.endswith('__main__')]\n"
        "for n in names: importlib.import_module(n)\n"
        "import jax\n"
        "assert not jax.config.jax_enable_x64, 'float64 switched on by an import'\n"
        "mpl = sys.modules.get('matplotlib')\n"
        "assert mpl is None or mpl.rcParams._get_backend_or_none() is None, 'backend chosen'\n"
        "print(len(names))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin", "MPLBACKEND": ""},
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert int(res.stdout.split()[-1]) > 50


#: Folders of tests/ that are not a source folder: data files and the recorded golden values.
NOT_SOURCE_FOLDERS = {"data", "golden", "__pycache__"}


def test_tests_mirror_the_source_folders():
    """Every folder of tests/ is a source folder of beaminfer, and test file names are unique.

    pytest imports test modules by their base name (no ``__init__.py`` in tests/), so two
    ``test_x.py`` in two folders would collide; a folder named after no source folder would
    hold tests whose room is unclear.
    """
    source = {p.name for p in (ROOT / "src" / "beaminfer").iterdir() if p.is_dir()}
    folders = {p.name for p in (ROOT / "tests").iterdir() if p.is_dir()} - NOT_SOURCE_FOLDERS
    assert folders <= source, f"test folders without a source folder: {sorted(folders - source)}"
    names = [p.name for p in (ROOT / "tests").rglob("test_*.py")]
    repeated = sorted({n for n in names if names.count(n) > 1})
    assert not repeated, f"test file names used twice: {repeated}"
    assert not list((ROOT / "tests").rglob("__init__.py")), "tests/ holds no __init__.py"
