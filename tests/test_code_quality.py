"""The code's own rules, checked by the test command: ruff (with numpy-style docstrings on
every public function and class) and the import-linter layers contract (imports only go
down: formats < config < geometry < instrument < simulate < infer < science < report <
workflow < cli)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    path = str(exe) if exe.exists() else shutil.which(name)
    assert path, f"{name} is not installed (it is in the [test] extra)"
    return path


def test_ruff_passes():
    res = subprocess.run(
        [_tool("ruff"), "check", "src", "tests", "benchmarks", "scripts"],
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
    assert "1 kept, 0 broken" in res.stdout
