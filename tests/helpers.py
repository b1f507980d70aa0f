"""Helpers shared by the test modules (fixtures live in conftest.py)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def simulate_one(scenario_path, out_dir, **overrides):
    """Simulate a scenario file (with ``with_overrides`` sections) into ``out_dir``.

    Parameters
    ----------
    scenario_path : path-like
        A scenario TOML file.
    out_dir : path-like
        Where the TODs go (overwritten).
    **overrides
        Sections to replace, as :func:`beaminfer.config.scenario.with_overrides` takes.

    Returns
    -------
    list of Path
        The TOD files.
    """
    from beaminfer.config.scenario import load, with_overrides
    from beaminfer.simulate.run import simulate

    sc = load(scenario_path)
    if overrides:
        sc = with_overrides(sc, **overrides)
    return simulate(sc, out_dir, force=True, progress=False)
