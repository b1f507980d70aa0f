"""Wait for Dask tasks and collect their results as they arrive, watching the workers.

:func:`collect` is the loop that ``validate`` (:mod:`beaminfer.workflow.validate.ensemble`)
and ``campaign`` both need: wait for the first of the pending futures to finish, hand
its result to the caller (who writes it), keep the tasks that raised for one error at
the end, show the number of workers on the progress bar, and stop with a one-line
error when the scheduler has had no worker for too long (none joined, or all were
lost). A task whose worker dies is rescheduled by Dask itself; this loop only waits.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

from beaminfer.errors import BeamInferError


def n_workers(client) -> int:
    """Workers the scheduler knows now (asks it; a cached count could be stale).

    Parameters
    ----------
    client : distributed.Client
        Connected to the scheduler.

    Returns
    -------
    int
        The number of workers.
    """
    return len(client.nthreads())


def collect(
    client,
    pending: Iterable,
    on_result: Callable,
    *,
    where: str,
    worker_timeout_s: float,
    unfinished: Callable[[], str],
    bar=None,
    poll_s: float = 1.0,
) -> list[str]:
    """Wait for ``pending`` futures, handing each result to ``on_result`` as it arrives.

    Parameters
    ----------
    client : distributed.Client
        Connected to the scheduler that runs the futures.
    pending : iterable of distributed.Future
        The submitted tasks.
    on_result : callable
        ``on_result(future, result)``, called in this process for each task that
        finished, in the order they finish. It may return futures it submitted
        (follow-up tasks): they are waited for too.
    where : str
        Names the scheduler in the error.
    worker_timeout_s : float
        Seconds without any worker before giving up.
    unfinished : callable
        ``unfinished()`` says what is left undone, for the error (for example
        ``"3 simulation(s) unfinished (97 saved in out; rerun to finish)"``).
    bar : tqdm.tqdm, optional
        Progress bar: its postfix shows the number of workers; closed on the error.
    poll_s : float
        Seconds between looks at the number of workers while nothing finishes.

    Returns
    -------
    list of str
        ``"KEY: ExceptionType: message"`` of every task that raised (after its
        retries), or whose result could not be fetched; empty when all finished.

    Raises
    ------
    BeamInferError
        The scheduler had no worker for ``worker_timeout_s`` seconds.
    """
    from distributed import wait

    pending = set(pending)
    lost: list[str] = []
    no_worker_since = None
    while pending:
        try:
            now, pending = wait(pending, timeout=poll_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            now = ()
        for fut in now:
            try:
                result = fut.result()
            except Exception as exc:  # KilledWorker after repeated deaths, or a bug
                lost.append(f"{fut.key}: {type(exc).__name__}: {exc}")
                continue
            more = on_result(fut, result)
            if more:
                pending |= set(more)
        alive = n_workers(client) if pending else 1
        if bar is not None:
            bar.set_postfix(workers=alive, refresh=False)
        if alive:
            no_worker_since = None
            continue
        no_worker_since = no_worker_since or time.monotonic()
        if time.monotonic() - no_worker_since > worker_timeout_s:
            if bar is not None:
                bar.close()
            raise BeamInferError(
                f"no Dask worker left on {where} for {worker_timeout_s:g} s; {unfinished()}"
            )
    return lost
