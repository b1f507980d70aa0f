"""Provenance: the git commit of a checkout in every version record; absent without git."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from beaminfer.formats import provenance

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def fresh_git_record():
    provenance.git_record.cache_clear()
    yield
    provenance.git_record.cache_clear()


def test_version_record_names_the_checkout_commit(fresh_git_record):
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    rec = provenance.version_record()
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    assert rec["git_commit"] == head and isinstance(rec["git_dirty"], bool)
    attrs = provenance.version_attrs()
    assert attrs["git_commit"] == head and attrs["git_dirty"] in (0, 1)


def test_no_git_no_field_and_no_failure(fresh_git_record, monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # git cannot be found
    rec = provenance.version_record()
    assert rec == {provenance.VERSION_KEY: provenance.__version__}
