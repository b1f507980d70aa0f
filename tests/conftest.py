"""Shared fixtures: small scenarios and simulated transits, built once per session."""

from __future__ import annotations

import os

# One BLAS/OpenMP thread per test process, set before numpy is first imported: the tiers
# run as ``-n 2`` on 2 cores, so a second BLAS thread only competes with the other worker,
# and on a busy machine OpenBLAS's spinning threads made the windows' ``eigh`` many times
# dearer (issue 27: test_window_envelope.py + test_window.py 80 s of user CPU -> 31 s at
# load 3.8; benchmarks/bench_window_eigh.py, docs/benchmarks.md). setdefault: a run may
# still ask for more.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from helpers import MODELS, simulate_one  # noqa: E402

from beaminfer.runtime import enable_compile_cache, enable_float64, use_agg_backend  # noqa: E402

enable_float64()
use_agg_backend()
# JAX's persistent compilation cache in the user's cache folder, as every command uses it,
# from the session's first compile on (before, a worker switched it on only once a test ran
# a command or asked for a ProgramCache in process): a program compiled by an earlier run
# is loaded, not compiled again (issue 27; with the BLAS thread above,
# tests/beams/test_beam_models.py + tests/infer/test_infer_map.py 41.6 s of CPU -> 20.1 s,
# warm, benchmarks/bench_test_tier.py). XDG_CACHE_HOME moves it.
enable_compile_cache()


@pytest.fixture(scope="session")
def models_dir() -> Path:
    return MODELS


@pytest.fixture(scope="session")
def paper_elliptical():
    from beaminfer.config.scenario import load

    return load(MODELS / "paper_jupiter1_elliptical.toml")


@pytest.fixture(scope="session")
def paper_geometry():
    """Mission geometry of the paper scenarios (both planets)."""
    from beaminfer.config.scenario import load
    from beaminfer.simulate.mission import build_geometry

    return build_geometry(load(MODELS / "paper_elliptical.toml"))


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory):
    """A directory to hold simulated TODs shared by several test modules."""
    return tmp_path_factory.mktemp("sims")


@pytest.fixture(scope="session")
def tods(tmp_path_factory):
    """Simulated TOD paths of the paper cases, keyed (case, planet, transit)."""
    out = {}
    for case, name in (
        ("elliptical", "paper_elliptical.toml"),
        ("circular", "paper_circular.toml"),
        ("pointing", "paper_pointing_error.toml"),
    ):
        d = tmp_path_factory.mktemp(case)
        for p in simulate_one(MODELS / name, d):
            planet, number = p.stem.split("_")
            out[(case, planet, int(number))] = p
    return out
