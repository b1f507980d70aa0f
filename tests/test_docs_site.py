"""The documentation site: the CLI page in sync, every scenario key documented, the nav
complete, and ``mkdocs build --strict`` (where mkdocs is installed)."""

import dataclasses
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from beaminfer.config import scenario

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _cli_page_module():
    spec = importlib.util.spec_from_file_location("cli_md", DOCS / "reference" / "cli_md.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cli_page_is_in_sync_with_the_commands(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    mod = _cli_page_module()
    want = mod.render()
    assert (DOCS / "reference" / "cli.md").read_text() == want, (
        "docs/reference/cli.md is stale: run python docs/reference/cli_md.py"
    )
    from beaminfer.cli import COMMANDS

    assert want.count("\n## beaminfer ") == len(COMMANDS)


def documented_keys(text: str) -> set[str]:
    """The ``section.key`` names of docs/scenarios.md's key table.

    A first cell lists one or more keys in backticks: ``a.b``, then ``a.c`` or ``c`` (same
    section) or ``_z_km`` (the previous key with as many trailing words replaced)."""
    keys = set()
    for line in text.splitlines():
        if not line.startswith("| `"):
            continue
        section = prev = None
        for tok in re.findall(r"`([^`]+)`", line.split("|")[1]):
            if "." in tok:
                section, name = tok.split(".", 1)
            elif tok.startswith("_") and prev:
                n = tok.count("_")
                name = "_".join(prev.split("_")[:-n]) + tok
            else:
                name = tok
            keys.add(f"{section}.{name}")
            prev = name
    return keys


def test_key_parser():
    text = "| `m.lissajous_amplitude_y_km`, `_z_km` | 0 |\n| `s.smearing`, `smearing_oversample` |"
    assert documented_keys(text) == {
        "m.lissajous_amplitude_y_km", "m.lissajous_amplitude_z_km", "s.smearing",
        "s.smearing_oversample",
    }  # fmt: skip


def test_every_scenario_key_is_documented():
    keys = documented_keys((DOCS / "scenarios.md").read_text())
    want = {
        f"{section}.{f.name}"
        for section, cls in scenario._SECTIONS.items()
        for f in dataclasses.fields(cls)
    }
    missing = sorted(want - keys)
    assert not missing, f"scenario keys not in docs/scenarios.md's table: {missing}"
    text = (DOCS / "scenarios.md").read_text()
    for top in ("name", "description", "seed"):
        assert f"`{top}`" in text


def _nav_pages() -> set[str]:
    return set(re.findall(r":\s+(\S+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), re.M))


def test_nav_lists_every_page_and_only_pages_that_exist():
    nav = _nav_pages()
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert nav <= pages, f"nav names missing pages: {sorted(nav - pages)}"
    assert pages <= nav, f"pages not in mkdocs.yml's nav: {sorted(pages - nav)}"


@pytest.mark.slow
@pytest.mark.skipif(
    shutil.which("mkdocs") is None and importlib.util.find_spec("mkdocs") is None,
    reason="mkdocs not installed (pip install -e '.[docs]')",
)
def test_site_builds_strict(tmp_path):
    if importlib.util.find_spec("mkdocstrings") is None:
        pytest.skip("mkdocstrings not installed (pip install -e '.[docs]')")
    res = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "s")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    index = (tmp_path / "s" / "index.html").read_text()
    assert "Getting started" in index
    api = (tmp_path / "s" / "reference" / "api" / "index.html").read_text()
    import beaminfer

    for name in beaminfer.API:
        assert f'id="beaminfer.api.{name}"' in api, name
