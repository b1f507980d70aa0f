"""Provenance: the git commit of a checkout in every version record; absent without git."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from beaminfer.formats import provenance

ROOT = Path(__file__).resolve().parents[2]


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


def test_tod_and_posterior_carry_the_version_record(tmp_path):
    """The TOD's and the posterior's attributes carry the same version record as the JSON."""
    from helpers import MODELS, simulate_one

    from beaminfer.formats.posterior import read_posterior
    from beaminfer.formats.provenance import version_attrs
    from beaminfer.formats.tod import read_tod
    from beaminfer.workflow.sample import sample_products

    tod = simulate_one(MODELS / "paper_jupiter1_elliptical.toml", tmp_path)[0]
    expected = version_attrs()
    attrs = read_tod(tod).attrs
    for key, value in expected.items():
        assert attrs[key] == value, key
    paths = sample_products(
        [str(tod)], "elliptical", tmp_path, chains=2, draws=60, warmup=60, progress=False
    )
    post = read_posterior(paths["posterior"]).posterior.attrs
    for key, value in expected.items():
        assert post[key] == value, key
