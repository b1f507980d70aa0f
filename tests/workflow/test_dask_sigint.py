"""A Ctrl-C reaches the command, not its Dask workers (issue 28: SIGINT to the process
group made the workers print tracebacks after the command's one line)."""

from __future__ import annotations

import signal


def _sigint_blocked() -> bool:
    import signal as s

    return s.SIGINT in s.pthread_sigmask(s.SIG_BLOCK, [])


def test_the_local_clusters_processes_block_sigint_this_one_does_not():
    from distributed import Client

    from beaminfer.workflow.dask_session import local_cluster

    assert not _sigint_blocked()
    cluster = local_cluster(1, dashboard_address=None)
    try:
        assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])  # restored
        with Client(cluster) as client:
            client.wait_for_workers(1, timeout=120)
            assert all(client.run(_sigint_blocked).values())
            assert client.run_on_scheduler(_sigint_blocked)
    finally:
        cluster.close()
