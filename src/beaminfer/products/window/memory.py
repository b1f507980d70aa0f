"""The memory a window takes, from lmax, the draws and the models, against what is free.

A window holds float64 arrays of shape (n_draws, lmax + 1) (the draws of B_l and of
B_l^2, their quantile and centred copies, the simultaneous band's scaled draws:
:data:`DRAW_ARRAYS`) and, for each beam model, two of shape (lmax + 1, lmax + 1) (the
covariance cov(B_l, B_l') and the working copy of its eigen-decomposition:
:data:`COV_ARRAYS`). The covariance grows as lmax^2: 25.6 GB at lmax = 40 000, whatever
the draws. An lmax whose
window does not fit the memory available now is refused before any work (no module
beyond the standard library is imported here: the command line checks ``--lmax`` as
it is parsed).
"""

from __future__ import annotations

import os

from beaminfer.errors import BeamInferError

#: Arrays of (n_draws, lmax + 1) float64 a window holds at once.
DRAW_ARRAYS = 6
#: Arrays of (lmax + 1, lmax + 1) float64, per model: the covariance and eigh's copy.
COV_ARRAYS = 2


def window_bytes(lmax: int, n_draws: int = 0, n_models: int = 1) -> int:
    """The bytes the window of ``n_draws`` draws of ``n_models`` models to ``lmax`` takes.

    Parameters
    ----------
    lmax : int
        Largest multipole.
    n_draws : int
        Posterior draws, all models together (0: the covariance alone, what any window
        takes).
    n_models : int
        Beam models (an envelope or a stack holds each model's covariance).

    Returns
    -------
    int
        8 bytes x (DRAW_ARRAYS n_draws (lmax + 1) + n_models COV_ARRAYS (lmax + 1)^2).
    """
    n = int(lmax) + 1
    return 8 * (DRAW_ARRAYS * int(n_draws) * n + int(n_models) * COV_ARRAYS * n * n)


def available_bytes() -> int | None:
    """The memory available to a new allocation now (psutil's ``available``, else the
    free physical pages); None when the system does not say."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:  # noqa: BLE001 - psutil missing or unable: ask the OS
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None


def _gib(b: float) -> str:
    return f"{b / 2**30:.3g} GiB"


def memory_problem(lmax: int, n_draws: int = 0, n_models: int = 1, available=None) -> str | None:
    """Why the window cannot be computed in memory (one line), or None when it fits.

    Parameters
    ----------
    lmax, n_draws, n_models : int
        As :func:`window_bytes`.
    available : int, optional
        Bytes available (default :func:`available_bytes`; unknown: no refusal).

    Returns
    -------
    str or None
        The memory needed against the memory available, and what to lower.
    """
    need = window_bytes(lmax, n_draws, n_models)
    free = available_bytes() if available is None else int(available)
    if free is None or need <= free:
        return None
    what = f"{n_draws} draws x {lmax + 1} multipoles and " if n_draws else ""
    models = f" for each of {n_models} models" if n_models > 1 else ""
    return (
        f"lmax {lmax} needs about {_gib(need)} of memory ({what}the (lmax + 1)^2 covariance"
        f"{models}), {_gib(free)} is available: lower lmax"
    )


def check_window_memory(lmax: int, n_draws: int = 0, n_models: int = 1, available=None) -> None:
    """Refuse a window that does not fit the memory available (:func:`memory_problem`).

    Raises
    ------
    BeamInferError
        Naming the memory needed and the memory available.
    """
    problem = memory_problem(lmax, n_draws, n_models, available)
    if problem is not None:
        raise BeamInferError(problem)
