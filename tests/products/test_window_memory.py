"""``window --lmax``: bounded by the memory the window needs, not by a fixed number
(issue 28): the (lmax + 1)^2 covariance as ``--lmax`` is parsed, the draws once read."""

from __future__ import annotations

import types

import pytest

from beaminfer.errors import BeamInferError
from beaminfer.products.window import memory


def test_the_estimate_counts_draws_multipoles_and_the_covariance():
    n = 40_001
    assert memory.window_bytes(40_000) == 8 * memory.COV_ARRAYS * n * n  # 25.6 GB
    assert memory.window_bytes(40_000, 1000, 2) == 8 * (
        memory.DRAW_ARRAYS * 1000 * n + 2 * memory.COV_ARRAYS * n * n
    )
    assert memory.window_bytes(800, 200) < 2**26  # a usual window: tens of MB


def test_a_window_that_fits_passes_one_that_does_not_is_named():
    need = memory.window_bytes(5000, 400)
    assert memory.memory_problem(5000, 400, available=need) is None
    text = memory.memory_problem(5000, 400, available=need - 1)
    assert text.startswith("lmax 5000 needs about 0.") and "400 draws x 5001 multipoles" in text
    assert "GiB is available: lower lmax" in text and "\n" not in text
    with pytest.raises(BeamInferError, match="needs about"):
        memory.check_window_memory(5000, 400, available=need - 1)


def test_available_memory_is_known_here():
    free = memory.available_bytes()
    assert free is not None and free > 2**20


@pytest.mark.parametrize("lmax", ["1e8", "100000000", "3000000"])
def test_window_lmax_beyond_memory_is_one_line_before_any_file_is_read(tmp_path, capsys, lmax):
    """1e8 would be 1.6e17 bytes, 3e6 about 134 TiB: refused as the argument is parsed
    (the posterior named does not even exist), one line naming the memory."""
    from beaminfer.cli import main

    out = tmp_path / "w"
    rc = main(["window", str(tmp_path / "p.nc"), "--lmax", lmax, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "argument --lmax: lmax" in err and "of memory" in err and "is available" in err
    assert not out.exists()


def test_an_lmax_that_fits_is_taken_whatever_its_size(monkeypatch):
    """The bound follows the memory: 60 000 (above the former fixed 40 000) is taken where
    the memory holds it, 2 000 refused where it does not."""
    from beaminfer.cli.args import LMAX

    monkeypatch.setattr(memory, "available_bytes", lambda: 10**12)
    assert LMAX("60000") == 60000
    monkeypatch.setattr(memory, "available_bytes", lambda: 10**6)
    with pytest.raises(Exception, match="lmax 2000 needs about"):
        LMAX("2000")


def test_the_pipeline_counts_the_draws_before_computing(monkeypatch):
    """With the posteriors read, their draws count: refused before any B_l is computed."""
    from beaminfer.products.window import pipeline

    many = [types.SimpleNamespace(n_draws=100_000)] * 2
    monkeypatch.setattr(pipeline.SingleModel, "read", lambda self, paths: many)
    monkeypatch.setattr(pipeline.SingleModel, "check_count", lambda self, paths: None)

    def weigh(*a):
        raise AssertionError("computed past the memory check")

    monkeypatch.setattr(pipeline.SingleModel, "weigh", weigh)
    need = memory.window_bytes(3000, 200_000, 2)
    monkeypatch.setattr(memory, "available_bytes", lambda: need - 1)
    with pytest.raises(BeamInferError, match="200000 draws x 3001 multipoles"):
        pipeline.window_pipeline(["a.nc", "b.nc"], None, lmax=3000)
