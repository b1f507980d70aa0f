"""The one Dask session of an ensemble or a campaign: cluster, client, worker, plugins.

:func:`dask_session` is a context manager: it starts a loopback-only LocalCluster
(:func:`local_cluster`) unless given a scheduler's address, connects a client (a
one-line error if the scheduler cannot be reached), waits for a first worker
(:func:`wait_for_a_worker`), and on leaving unregisters the worker plugins registered
through it, closes the client and closes the cluster it started, whatever happened
inside. The validation ensemble (:mod:`beaminfer.workflow.validate.ensemble`) and the
campaign (:mod:`beaminfer.workflow.campaign.run`) both run in one.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
from collections.abc import Iterator
from dataclasses import dataclass, field
from multiprocessing import resource_tracker

import dask
from distributed import Client, LocalCluster

from beaminfer.errors import BeamInferError

#: where the LocalCluster listens unless asked otherwise: this machine only
LOCAL_HOST = "127.0.0.1"
#: the LocalCluster's dashboard: on this machine only, a free port
DASHBOARD_ADDRESS = f"{LOCAL_HOST}:0"
#: seconds to wait for a first worker, or for one to come back when all are lost
WORKER_TIMEOUT_S = 60.0


def check_session_options(scheduler: str | None, n_workers: int | None) -> None:
    """Refuse a bad scheduler address or worker count before anything starts.

    Parameters
    ----------
    scheduler : str or None
        ``tcp://HOST:PORT`` (or ``tls://``) of a running scheduler.
    n_workers : int or None
        LocalCluster workers (None or 0: one per core).

    Raises
    ------
    BeamInferError
        A negative worker count or an address that is not ``tcp://`` or ``tls://``.
    """
    if n_workers is not None and n_workers < 0:
        raise BeamInferError(f"--workers must be >= 0, got {n_workers}")
    if scheduler is not None and not scheduler.startswith(("tcp://", "tls://")):
        raise BeamInferError(f"--scheduler must look like tcp://HOST:PORT, got {scheduler!r}")


def local_cluster(
    n_workers: int,
    *,
    dashboard_address: str | None = DASHBOARD_ADDRESS,
    threads_per_worker: int = 1,
):
    """A LocalCluster of worker processes (single-threaded by default) on 127.0.0.1 only.

    The scheduler, the workers, their nannies and the dashboard bind the loopback
    interface, so nothing is reachable from another machine.

    Parameters
    ----------
    n_workers : int
        Worker processes.
    dashboard_address : str or None
        ``HOST:PORT`` of the scheduler's dashboard (``127.0.0.1:0``: loopback, a
        free port); None switches it off. Only this address is the user's to widen.
    threads_per_worker : int
        Task threads per worker process (they share its compiled programs).

    Returns
    -------
    distributed.LocalCluster
        The running cluster; the caller closes it.
    """
    # off: Dask still serves its HTTP endpoints (health, metrics), on loopback and a free port
    with _sigint_blocked():  # the cluster's processes never see a Ctrl-C: this one closes them
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=threads_per_worker,
            processes=True,
            host=LOCAL_HOST,
            dashboard_address=dashboard_address or DASHBOARD_ADDRESS,
            scheduler_kwargs={"dashboard": dashboard_address is not None},
            worker_dashboard_address=None,
            env={
                "OMP_NUM_THREADS": "1",
                "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
                # workers sharing a GPU: each takes what it needs, not 75 % of it up front
                "XLA_PYTHON_CLIENT_PREALLOCATE": os.environ.get(
                    "XLA_PYTHON_CLIENT_PREALLOCATE", "false"
                ),
            },
            silence_logs=logging.ERROR,  # a worker killed as the cluster closes is no news
        )


def _quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker with its stderr on /dev/null (a no-op when
    it runs): a command that a signal ends leaves with ``os._exit``, and the tracker would
    print a warning about the cluster's semaphores after the command's last line."""
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        resource_tracker.ensure_running()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while the LocalCluster is made.

    The thread that runs the cluster's event loop, the scheduler's and the nannies'
    processes and the workers they start inherit the mask: a Ctrl-C in a terminal (sent to
    the whole foreground process group) reaches this process alone, which ends the command
    and closes the cluster itself (issue 28: the workers printed tracebacks). A SIGINT that
    arrives meanwhile is delivered to another thread of this process (the signal watcher)
    and handled as always, or kept pending until the mask is restored.
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    _quiet_resource_tracker()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def wait_for_a_worker(client, timeout_s: float, where: str) -> None:
    """Wait until the scheduler has a worker; a one-line error after ``timeout_s``.

    Parameters
    ----------
    client : distributed.Client
        Connected to the scheduler.
    timeout_s : float
        Seconds to wait.
    where : str
        Names the scheduler in the error.

    Raises
    ------
    BeamInferError
        No worker joined in time.
    """
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError as exc:
        raise BeamInferError(
            f"no Dask worker joined the scheduler {where} within {timeout_s:g} s; "
            "start workers (dask worker ADDRESS) or run without --scheduler"
        ) from exc


@dataclass
class DaskSession:
    """A connected client with a worker, and the plugins to take down on leaving.

    Attributes
    ----------
    client : distributed.Client
        The client.
    where : str
        The scheduler's address (what error messages name).
    plugins : list of str
        Names of the worker plugins registered through :meth:`register`.
    """

    client: object
    where: str
    plugins: list = field(default_factory=list)

    def register(self, plugin, name: str) -> None:
        """Register a worker plugin under ``name``; it is unregistered on leaving."""
        self.plugins.append(name)
        self.client.register_plugin(plugin, name=name)


@contextlib.contextmanager
def dask_session(
    scheduler: str | None = None,
    *,
    n_workers: int,
    dashboard_address: str | None = DASHBOARD_ADDRESS,
    threads_per_worker: int = 1,
    connect_timeout_s: float = 30.0,
    worker_timeout_s: float = WORKER_TIMEOUT_S,
    worker_saturation: float | None = None,
) -> Iterator[DaskSession]:
    """A Dask session: a LocalCluster or a scheduler, a client, a first worker.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (checked with :func:`check_session_options`);
        None starts :func:`local_cluster`.
    n_workers : int
        LocalCluster workers (unused with ``scheduler``).
    dashboard_address : str or None
        The LocalCluster's dashboard; None switches it off.
    threads_per_worker : int
        LocalCluster task threads per worker process.
    connect_timeout_s : float
        Seconds to try to reach the scheduler.
    worker_timeout_s : float
        Seconds to wait for a first worker.
    worker_saturation : float, optional
        The LocalCluster scheduler's ``distributed.scheduler.worker-saturation``
        (1.0: one task per worker thread at a time); None: Dask's default.

    Yields
    ------
    DaskSession
        The client with at least one worker.

    Raises
    ------
    BeamInferError
        An unreachable scheduler, or no worker within ``worker_timeout_s``.
    """
    cluster = None
    if scheduler is None:
        config = (
            {}
            if worker_saturation is None
            else {"distributed.scheduler.worker-saturation": worker_saturation}
        )
        with dask.config.set(config):
            cluster = local_cluster(
                n_workers,
                dashboard_address=dashboard_address,
                threads_per_worker=threads_per_worker,
            )
    try:
        client = Client(
            cluster if cluster is not None else scheduler, timeout=f"{connect_timeout_s}s"
        )
    except OSError as exc:
        if cluster is not None:
            cluster.close()
        raise BeamInferError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from exc
    session = DaskSession(client, scheduler or cluster.scheduler_address)
    try:
        wait_for_a_worker(client, worker_timeout_s, session.where)
        yield session
    except KeyboardInterrupt:
        # interrupted: the tasks cancelled as the cluster closes are no news either
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        raise
    finally:
        for name in session.plugins:
            try:
                client.unregister_worker_plugin(name)
            except Exception:  # noqa: BLE001 - the scheduler is gone: nothing left to clean
                pass
        client.close()
        if cluster is not None:
            cluster.close()
