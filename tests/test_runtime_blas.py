"""One BLAS thread for the loops of small noise-block factorisations (beaminfer.runtime)."""

from __future__ import annotations

import contextlib

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from beaminfer.infer import noise_cov, noise_crossings
from beaminfer.runtime import single_threaded_blas


def _blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


#: the suite runs on one BLAS thread (OPENBLAS_NUM_THREADS=1, tests/conftest.py): each check
#: here raises it to this first, or the limit could not be seen
TWO = dict(limits=2, user_api="blas")


def test_single_threaded_blas_limits_and_restores():
    with threadpool_limits(**TWO):
        before = _blas_threads()
        assert before, "numpy links a BLAS threadpoolctl can see"
        assert max(before) == 2
        with single_threaded_blas():
            assert set(_blas_threads()) == {1}
        assert _blas_threads() == before


def test_noise_block_loops_run_on_one_blas_thread(monkeypatch):
    """The ring blocks and the crossings' blocks are factorised inside the limit."""
    seen = []

    @contextlib.contextmanager
    def recording():
        with single_threaded_blas():
            seen.append(set(_blas_threads()))
            yield

    monkeypatch.setattr(noise_crossings, "single_threaded_blas", recording)
    monkeypatch.setattr(noise_cov, "single_threaded_blas", recording)
    rate = 8.0
    t = np.arange(400) / rate
    spec = noise_cov.NoiseSpec(0.5, 0.5, 1.2, rate, 1.0 / 50.0, 1, 60.0, "imported")
    r = np.random.default_rng(0).standard_normal(t.size)
    with threadpool_limits(**TWO):
        noise_crossings.crossing_whiteners(spec, t, np.arange(180, 196), r)
        ring = np.repeat(np.arange(4), 100)
        noise_cov.ring_whiteners(spec, t, ring, 4, keep=np.arange(0, 400, 3), fixed_resid=r)
        assert max(_blas_threads()) == 2  # restored after each loop
    assert seen == [{1}, {1}]
