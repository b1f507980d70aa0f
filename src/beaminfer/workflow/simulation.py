"""A simulation's products: the TODs of every transit and the input beam's true window."""

from __future__ import annotations

from pathlib import Path

from beaminfer.products.window.truth import write_true_window


def simulate_products(
    sc, out_dir, *, seed: int | None = None, force: bool = False, progress: bool = True, check=None
) -> list[Path]:
    """Simulate the scenario's transits, then write its input beam's true B_l beside them.

    Parameters
    ----------
    sc : beaminfer.config.scenario.Scenario
        The scenario.
    out_dir : path-like
        Output folder (created).
    seed : int, optional
        Random seed; default the scenario's.
    force : bool
        Overwrite existing files.
    progress : bool
        Show the simulator's progress bar.
    check : callable, optional
        Interrupt latch (:class:`beaminfer.workflow.interrupt.Interrupt`).

    Returns
    -------
    list of Path
        The TOD files (``<planet>_<n>.nc``), then ``beam_window_true.fits`` and
        ``beam_window_true.csv`` (:mod:`beaminfer.products.window.truth`).
    """
    from beaminfer.simulate.run import simulate

    tods = simulate(sc, out_dir, seed=seed, force=force, progress=progress, check=check)
    truth = write_true_window(sc, out_dir, seed=sc.seed if seed is None else seed)
    return [*tods, *truth]
