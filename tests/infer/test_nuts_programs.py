"""The compiled NUTS programs: same posterior as numpyro.infer.MCMC, disk cache round trip."""

from __future__ import annotations

import numpy as np
import pytest

from beaminfer.formats.tod import load_transits
from beaminfer.infer import programs
from beaminfer.infer.fit import fit_map
from beaminfer.infer.models import BeamModel
from beaminfer.infer.sample import posterior_draws, run_nuts


@pytest.fixture(scope="module")
def jupiter(tods):
    m = BeamModel("elliptical", load_transits([tods[("elliptical", "jupiter", 1)]]))
    return m, fit_map(m)


@pytest.fixture
def fresh_programs(tmp_path):
    """An empty program cache with a private disk folder."""
    return programs.ProgramCache(tmp_path / "programs")


def test_chunk_length():
    assert programs.chunk_length(500, 1000) == 100  # warmup ends on a chunk boundary
    assert programs.chunk_length(300, 500) == 50
    assert programs.chunk_length(500, 1100) == 100
    assert programs.chunk_length(499, 1001) == 75  # gcd 1: 20 equal chunks
    assert programs.chunk_length(499, 1000) == 1499  # 1499 is prime: one chunk
    assert programs.chunk_length(3, 4) == 1


# slow (issue 27, ~9 s): two engines x 4 chains x 800 steps; numpyro's MCMC engine serves only
# the benchmark; the scan engine's draws are checked fast by the tests below
@pytest.mark.slow
def test_scan_engine_matches_numpyro_mcmc(jupiter):
    """Both engines drive the same NUTS kernel: posteriors agree within Monte Carlo error."""
    m, fit = jupiter
    draws = {}
    for engine in ("scan", "mcmc"):
        res, _ = run_nuts(
            m,
            chains=4,
            draws=500,
            warmup=300,
            seed=4,
            progress=False,
            map_result=fit,
            engine=engine,
        )
        assert res.z.shape == (4, 500, 6)
        assert res.stats["diverging"].shape == (4, 500)
        assert not res.stats["diverging"].any()
        draws[engine] = posterior_draws(m, res)
    for name in ("dx_arcmin", "dy_arcmin", "log_sigma", "g1", "g2", "log_r_k"):
        a, b = (np.asarray(draws[e][name]).reshape(-1) for e in ("scan", "mcmc"))
        sd = b.std()
        assert abs(a.mean() - b.mean()) < 0.15 * sd, name
        assert abs(a.std() / sd - 1) < 0.1, name


def test_progress_bar_gives_the_same_draws(jupiter, capsys):
    m, fit = jupiter
    kw = dict(chains=2, draws=100, warmup=100, seed=3, map_result=fit)
    a, _ = run_nuts(m, progress=False, **kw)
    b, _ = run_nuts(m, progress=True, **kw)
    np.testing.assert_array_equal(a.z, b.z)
    assert "NUTS, 2 chains: sampling" in capsys.readouterr().err


def test_programs_round_trip_through_the_disk_cache(jupiter, fresh_programs, monkeypatch):
    m, fit = jupiter
    kw = dict(chains=2, draws=100, warmup=100, seed=5, progress=False, map_result=fit)
    first, _ = run_nuts(m, program_cache=fresh_programs, **kw)
    folder = fresh_programs.folder
    saved = sorted(p.suffix for p in folder.iterdir())
    assert saved == [".chunk", ".init"]

    # a new process: nothing in memory, the programs load from disk without tracing
    traced = []
    real_trace = programs._trace
    monkeypatch.setattr(programs, "_trace", lambda *a: traced.append(a) or real_trace(*a))
    again, _ = run_nuts(m, program_cache=programs.ProgramCache(folder), **kw)
    assert traced == []
    np.testing.assert_array_equal(first.z, again.z)

    # the same cache again: the programs come from memory
    run_nuts(m, program_cache=fresh_programs, **kw)
    assert traced == []

    # damaged entries are retraced, not trusted
    for p in folder.iterdir():
        p.write_bytes(b"not a program")
    third, _ = run_nuts(m, program_cache=programs.ProgramCache(folder), **kw)
    assert len(traced) == 1
    np.testing.assert_array_equal(first.z, third.z)


def test_no_cache_traces_in_memory_only(jupiter, tmp_path, monkeypatch):
    """Without a ProgramCache each call traces its own programs and writes nothing."""
    m, fit = jupiter
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    traced = []
    real_trace = programs._trace
    monkeypatch.setattr(programs, "_trace", lambda *a: traced.append(a) or real_trace(*a))
    kw = dict(chains=2, draws=100, warmup=100, seed=5, progress=False, map_result=fit)
    a, _ = run_nuts(m, **kw)
    b, _ = run_nuts(m, **kw)
    assert len(traced) == 2
    assert list(tmp_path.iterdir()) == []
    np.testing.assert_array_equal(a.z, b.z)


def test_whiten_returns_a_new_model(jupiter):
    """BeamModel is frozen: whitening leaves the model as it was."""
    import dataclasses

    m, fit = jupiter
    w = m.whiten(fit["_vec"], fit["_cov"])
    assert m.whitening is None and m.likelihood_arrays is m.arrays
    assert w.whitening is not None and w is not m
    assert w.likelihood_arrays[0]["obs"].size % 512 == 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.pointing = True


def test_disk_key_depends_on_the_structure(jupiter):
    m, _ = jupiter
    key = (programs.structure(m), 4, 100, 500, 0.8)
    other = (programs.structure(m), 4, 100, 400, 0.8)
    assert programs._disk_key(key) != programs._disk_key(other)
    assert programs._disk_key(key) == programs._disk_key(key)
