"""A validation ensemble on Dask: schedule the simulations, keep their results on disk.

Each simulation (:mod:`beaminfer.science.validate.simulation`) runs in a Dask worker
process. A worker plugin gives every worker its own
:class:`~beaminfer.science.validate.simulation.SimulationRunner`, so each worker
builds the mission geometry, the beam prior and the traced NUTS programs once per
ensemble; a worker that joins or restarts gets one too. Results come back to this
process, which writes them (workers need no shared file system).
"""

from __future__ import annotations

import json
from pathlib import Path

from distributed import WorkerPlugin

from beaminfer.errors import BeamInferError
from beaminfer.science.validate.config import EnsembleConfig
from beaminfer.science.validate.simulation import SimulationRunner


class RunnerPlugin(WorkerPlugin):
    """Dask worker plugin holding the worker's :class:`SimulationRunner` of one ensemble.

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.
    """

    def __init__(self, cfg: EnsembleConfig):
        self.cfg = cfg
        self.name = plugin_name(cfg)
        self.runner: SimulationRunner | None = None

    def setup(self, worker) -> None:
        """Give the worker its runner (nothing is built until the first simulation)."""
        self.runner = SimulationRunner(self.cfg)

    def teardown(self, worker) -> None:
        """Drop the runner and what it built."""
        self.runner = None


def plugin_name(cfg: EnsembleConfig) -> str:
    """Name of the ensemble's worker plugin (and prefix of its task keys)."""
    return f"beaminfer-sim-{cfg.digest()}"


def run_on_worker(name: str, index: int) -> dict:
    """Dask task: run simulation ``index`` with this worker's runner of plugin ``name``.

    Parameters
    ----------
    name : str
        :func:`plugin_name` of the ensemble.
    index : int
        The simulation.

    Returns
    -------
    dict
        :meth:`SimulationRunner.run`'s result.
    """
    from distributed import get_worker

    return get_worker().plugins[name].runner.run(index)


def result_path(out_dir: Path, index: int) -> Path:
    """Where simulation ``index``'s result is kept: ``out_dir/sims/sim_NNNNN.json``."""
    return Path(out_dir) / "sims" / f"sim_{index:05d}.json"


def _check_out_dir(cfg: EnsembleConfig, out_dir: Path, force: bool) -> None:
    from beaminfer.formats.files import write_json_atomic

    marker = out_dir / "ensemble.json"
    if marker.exists():
        old = json.loads(marker.read_text())
        if old.get("digest") != cfg.digest() and not force:
            raise BeamInferError(
                f"{out_dir} holds another ensemble (config digest {old.get('digest')}, this one "
                f"{cfg.digest()}); use another --out or --force to start over"
            )
        if old.get("digest") != cfg.digest():
            for p in (out_dir / "sims").glob("sim_*.json"):
                p.unlink()
    write_json_atomic(marker, {"digest": cfg.digest(), "config": cfg.to_dict()})


def finished(cfg: EnsembleConfig, out_dir: Path) -> dict[int, dict]:
    """Results already on disk for this configuration.

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.
    out_dir : pathlib.Path
        Its folder.

    Returns
    -------
    dict
        Result dicts by simulation index.
    """
    out = {}
    for i in range(cfg.n_sims):
        p = result_path(out_dir, i)
        if p.exists():
            try:
                rec = json.loads(p.read_text())
            except json.JSONDecodeError:  # pragma: no cover - writes are atomic
                continue
            if rec.get("config_digest") == cfg.digest():
                out[i] = rec
    return out


def run_ensemble(
    cfg: EnsembleConfig,
    out_dir,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    force: bool = False,
    retries: int = 2,
) -> list[dict]:
    """Run (or finish) the ensemble in ``out_dir``; returns every simulation's result.

    Without ``scheduler`` a ``dask.distributed.LocalCluster`` of single-threaded
    worker processes, one per core (or ``n_workers``), is started and closed;
    with a ``tcp://host:port`` address that cluster is used. Each result is
    written atomically to ``out_dir/sims/sim_NNNNN.json`` as soon as it arrives,
    by this process (workers need no shared file system); a rerun submits only
    the missing ones. A task whose worker dies is rescheduled by Dask, and one
    that raises is retried ``retries`` times.

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.
    out_dir : path-like
        Its folder (``ensemble.json`` and ``sims/``).
    scheduler : str, optional
        Address of a running Dask scheduler.
    n_workers : int, optional
        LocalCluster workers (None or 0: one per core, at most one per simulation).
    progress : bool
        Show a progress bar.
    force : bool
        Discard the results of another ensemble in ``out_dir``.
    retries : int
        Retries of a task that raises.

    Returns
    -------
    list of dict
        Every simulation's result, by index.

    Raises
    ------
    BeamInferError
        A bad scheduler address or worker count, an unreachable scheduler, another
        ensemble in ``out_dir`` (without ``force``), or simulations lost.
    """
    import os

    from distributed import Client, LocalCluster, as_completed
    from tqdm.auto import tqdm

    from beaminfer.formats.files import write_json_atomic

    if n_workers is not None and n_workers < 0:
        raise BeamInferError(f"--workers must be >= 0, got {n_workers}")
    if scheduler is not None and not scheduler.startswith(("tcp://", "tls://")):
        raise BeamInferError(f"--scheduler must look like tcp://HOST:PORT, got {scheduler!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _check_out_dir(cfg, out_dir, force)
    done = finished(cfg, out_dir)
    todo = [i for i in range(cfg.n_sims) if i not in done]
    if todo:
        cluster = None
        if scheduler is None:
            n = n_workers or min(len(todo), os.cpu_count() or 1)
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                env={"OMP_NUM_THREADS": "1", "XLA_FLAGS": os.environ.get("XLA_FLAGS", "")},
            )
        try:
            client = Client(cluster if cluster is not None else scheduler, timeout="30s")
        except OSError as exc:
            if cluster is not None:
                cluster.close()
            raise BeamInferError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from exc
        name = plugin_name(cfg)
        try:
            client.register_plugin(RunnerPlugin(cfg), name=name)
            futures = [
                client.submit(
                    run_on_worker, name, i, key=f"{name}-{i}", pure=False, retries=retries
                )
                for i in todo
            ]
            bar = tqdm(
                total=cfg.n_sims, initial=len(done), desc="simulations", disable=not progress
            )
            lost = []
            for fut in as_completed(futures):
                try:
                    rec = fut.result()
                except Exception as exc:  # KilledWorker after repeated deaths, or a bug
                    lost.append(f"{fut.key}: {type(exc).__name__}: {exc}")
                    continue
                write_json_atomic(result_path(out_dir, rec["index"]), rec)
                done[rec["index"]] = rec
                bar.update(1)
            bar.close()
            if lost:
                raise BeamInferError(
                    f"{len(lost)} simulation(s) lost (the others are saved in {out_dir}; "
                    f"rerun to retry them); first: {lost[0]}"
                )
        finally:
            try:
                client.unregister_worker_plugin(name)
            except Exception:  # noqa: BLE001 - the scheduler is gone: nothing left to clean
                pass
            client.close()
            if cluster is not None:
                cluster.close()
    return [done[i] for i in range(cfg.n_sims)]
