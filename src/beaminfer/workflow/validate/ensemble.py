"""A validation ensemble on Dask: schedule the simulations, keep their results on disk.

The simulations (:mod:`beaminfer.workflow.validate.simulation`) run in Dask worker
processes, in blocks of ``batch`` consecutive simulations (:func:`block_layout`; where
NUTS runs one fit per program, on a CPU, the ensemble ends with smaller blocks), and
one task simulates a block, runs its MAP fits in one compiled, vectorized program
(:func:`~beaminfer.infer.batched_fit.fit_map_batched`) and its NUTS fits batched
(:func:`~beaminfer.infer.batched.run_nuts_batched`). A block's
membership depends only on the index, the ensemble's size and ``batch``, so a rerun or a
retried task reproduces every result exactly; a rerun runs the blocks that miss a
result and writes only the missing
ones. ``batch=1`` runs each simulation on its own, one task each. A worker plugin gives
every worker its own
:class:`~beaminfer.workflow.validate.simulation.SimulationRunner`, so each worker
builds the mission geometry, the beam prior and the traced NUTS programs once per
ensemble; a worker that joins or restarts gets one too. Results come back to this
process, which writes them (workers need no shared file system), and the blocks'
timings to ``timeline.json`` (:class:`Timeline`).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from distributed import WorkerPlugin
from tqdm.auto import tqdm

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_json_atomic
from beaminfer.formats.provenance import version_record
from beaminfer.products.calibration.config import EnsembleConfig
from beaminfer.workflow.dask_session import (
    DASHBOARD_ADDRESS,
    WORKER_TIMEOUT_S,
    check_session_options,
    dask_session,
)
from beaminfer.workflow.dask_tasks import collect
from beaminfer.workflow.validate.simulation import SimulationRunner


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


def run_block_on_worker(
    name: str, indices: list[int], nuts_batch: int | None, map_batch: int
) -> list[dict]:
    """Dask task: run the block ``indices`` batched with this worker's runner of ``name``.

    Parameters
    ----------
    name : str
        :func:`plugin_name` of the ensemble.
    indices : list of int
        The block's simulations.
    nuts_batch : int or None
        Fits per compiled NUTS program (None: the worker's device decides).
    map_batch : int
        Fits per compiled MAP program (the block size: a short last block is filled up).

    Returns
    -------
    list of dict
        :meth:`SimulationRunner.run_block`'s results.
    """
    from distributed import get_worker

    return get_worker().plugins[name].runner.run_block(indices, nuts_batch, map_batch)


#: simulations per block (and fits per compiled NUTS program) unless asked otherwise
DEFAULT_BATCH = 8


def tail_sizes(batch: int) -> list[int]:
    """Sizes of the small blocks that end an ensemble of blocks of ``batch``.

    Half and quarter blocks, two of each (``[4, 4, 2, 2]`` for 8): the last tasks are
    short, so that no worker is left running a whole block while the others idle.

    Parameters
    ----------
    batch : int
        The block size.

    Returns
    -------
    list of int
        The sizes, in order.
    """
    return [k for k in (batch // 2, batch // 2, batch // 4, batch // 4) if k >= 1]


def block_layout(n_sims: int, batch: int, tail: bool = False) -> list[range]:
    """Every block of an ensemble of ``n_sims`` simulations, in order.

    Blocks of ``batch`` consecutive simulations (the last one shorter); with
    ``tail``, the last simulations are in the :func:`tail_sizes` blocks instead (as
    many of them as fit, from the end). Membership depends only on ``n_sims``,
    ``batch`` and ``tail``, so a rerun runs the same blocks.

    Parameters
    ----------
    n_sims : int
        Simulations in the ensemble.
    batch : int
        Block size.
    tail : bool
        End with smaller blocks.

    Returns
    -------
    list of range
        The blocks' indices.
    """
    end, last = n_sims, []
    for size in reversed(tail_sizes(batch) if tail else []):
        if end - size < batch:  # keep at least one whole block in front of the tail
            break
        last.insert(0, range(end - size, end))
        end -= size
    return [range(k, min(k + batch, end)) for k in range(0, end, batch)] + last


def blocks(n_sims: int, batch: int, todo, tail: bool = False) -> list[list[int]]:
    """The blocks of :func:`block_layout` that hold one of ``todo``.

    Parameters
    ----------
    n_sims : int
        Simulations in the ensemble.
    batch : int
        Block size.
    todo : iterable of int
        Simulations without a result.
    tail : bool
        End with smaller blocks (:func:`block_layout`).

    Returns
    -------
    list of list of int
        Each block's indices (all of them, finished ones too: a block is run whole).
    """
    todo = set(todo)
    return [list(b) for b in block_layout(n_sims, batch, tail) if todo.intersection(b)]


def worker_backend() -> str:
    """JAX's default backend in this process (run on each worker by :func:`one_fit_per_program`)."""
    import jax

    return jax.default_backend()


def one_fit_per_program(client, nuts_batch: int | None) -> bool:
    """Whether the workers run one NUTS fit per compiled program (so that a simulation's
    result does not depend on the other members of its block, and the ensemble can end
    with smaller blocks, :func:`block_layout`).

    Parameters
    ----------
    client : distributed.Client
        Connected to the workers.
    nuts_batch : int or None
        Fits per program asked for; None: each worker's device decides
        (:func:`~beaminfer.infer.batched.default_batch_size`: one on a CPU).

    Returns
    -------
    bool
        True for ``nuts_batch == 1``, or None with every worker on a CPU.
    """
    if nuts_batch is not None:
        return nuts_batch == 1
    try:
        backends = client.run(worker_backend)
    except Exception:  # noqa: BLE001 - a worker lost meanwhile: keep whole blocks
        return False
    return bool(backends) and set(backends.values()) == {"cpu"}


#: the ensemble's timeline of blocks, beside ``ensemble.json``
TIMELINE = "timeline.json"


class Timeline:
    """When each block ran, where, and where its time went, for ``timeline.json``.

    Times are seconds since :func:`run_ensemble` was called (``t_start``): the
    cluster's start, and per block (one task) the worker's process id, its start,
    end and arrival here, its CPU time, its phases and the programs it added (the
    ``block`` entry of its results, :class:`~beaminfer.workflow.validate.simulation.BlockClock`).

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.
    t_start : float
        Unix time at which the run started.
    """

    def __init__(self, cfg: EnsembleConfig, t_start: float):
        self.cfg = cfg
        self.t_start = t_start
        self.marks: dict[str, float] = {}
        self.blocks: list[dict] = []

    def mark(self, event: str) -> None:
        """Note that ``event`` (``cluster_ready``, ``submitted``) happened now."""
        self.marks[event] = time.time() - self.t_start

    def arrived(self, key: str, recs: list[dict]) -> None:
        """Note the results of task ``key`` arriving now."""
        entry = {"key": str(key), "arrived_s": time.time() - self.t_start}
        info = dict(recs[0].get("block") or {}) if recs else {}
        for k in ("start_unix", "end_unix"):
            if k in info:
                entry[k[: -len("_unix")] + "_s"] = info.pop(k) - self.t_start
        entry.update(info)
        self.blocks.append(entry)

    def to_dict(self) -> dict:
        """The timeline, JSON-able, with the version stamp and the ensemble's digest."""
        return {
            **version_record(),
            "config_digest": self.cfg.digest(),
            "seed": self.cfg.seed,
            "t_start_unix": self.t_start,
            "wall_s": time.time() - self.t_start,
            **self.marks,
            "blocks": sorted(self.blocks, key=lambda b: b.get("start_s", b["arrived_s"])),
        }

    def write(self, path: Path) -> None:
        """Write the timeline atomically to ``path``."""
        write_json_atomic(path, self.to_dict())


def result_path(out_dir: Path, index: int) -> Path:
    """Where simulation ``index``'s result is kept: ``out_dir/sims/sim_NNNNN.json``."""
    return Path(out_dir) / "sims" / f"sim_{index:05d}.json"


def _check_out_dir(cfg: EnsembleConfig, out_dir: Path, force: bool) -> bool:
    """Refuse another ensemble's folder (without ``force``); writes nothing.

    Returns
    -------
    bool
        Whether ``out_dir`` holds another ensemble's results, to discard when the
        first result of this one arrives.
    """
    marker = out_dir / "ensemble.json"
    if not marker.exists():
        return False
    try:
        old = json.loads(marker.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise BeamInferError(f"{marker} is unreadable ({exc}); use another --out") from exc
    if old.get("digest") == cfg.digest():
        return False
    if not force:
        raise BeamInferError(
            f"{out_dir} holds another ensemble (config digest {old.get('digest')}, this one "
            f"{cfg.digest()}); use another --out or --force to start over"
        )
    return True


def _claim_out_dir(cfg: EnsembleConfig, out_dir: Path, discard: bool) -> None:
    """Make ``out_dir``, discard another ensemble's results, write ``ensemble.json``."""
    (out_dir / "sims").mkdir(parents=True, exist_ok=True)
    if discard:
        for p in (out_dir / "sims").glob("sim_*.json"):
            p.unlink()
    write_json_atomic(out_dir / "ensemble.json", {"digest": cfg.digest(), "config": cfg.to_dict()})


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
    dashboard_address: str | None = DASHBOARD_ADDRESS,
    worker_timeout_s: float = WORKER_TIMEOUT_S,
    connect_timeout_s: float = 30.0,
    batch: int = DEFAULT_BATCH,
    nuts_batch: int | None = None,
    threads_per_worker: int = 1,
) -> list[dict]:
    """Run (or finish) the ensemble in ``out_dir``; returns every simulation's result.

    Without ``scheduler`` a ``dask.distributed.LocalCluster`` of single-threaded
    worker processes, one per core (or ``n_workers``), is started and closed
    (:func:`local_cluster`: it listens on 127.0.0.1 only); with a
    ``tcp://host:port`` address that cluster is used. Nothing is written before the
    scheduler is reached and the first result arrives: then ``ensemble.json``, and
    each result atomically to ``out_dir/sims/sim_NNNNN.json`` as it arrives, by this
    process (workers need no shared file system); a rerun submits only the missing
    ones. A task whose worker dies is rescheduled by Dask, and one that raises is
    retried ``retries`` times. When the scheduler has no worker (none joined, or all
    were lost) for ``worker_timeout_s``, the run stops with a one-line error; the
    progress bar shows the number of workers.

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
    dashboard_address : str or None
        The LocalCluster's dashboard, ``HOST:PORT`` (default 127.0.0.1, a free
        port); None switches it off. Unused with ``scheduler``.
    worker_timeout_s : float
        Seconds without any worker before giving up.
    connect_timeout_s : float
        Seconds to try to reach the scheduler.
    batch : int
        Simulations per task, their NUTS fits batched (see the module docstring);
        1 runs each simulation on its own.
    nuts_batch : int, optional
        Fits per compiled NUTS program within a block; None: each worker's device
        decides (:func:`~beaminfer.infer.batched.default_batch_size`: the whole
        block on a GPU, one at a time on a CPU, where lockstep trees cost more than
        batching saves).
    threads_per_worker : int
        LocalCluster task threads per worker process (unused with ``scheduler``):
        threads of one process share its compiled programs, which each process
        otherwise loads for itself.

    Returns
    -------
    list of dict
        Every simulation's result, by index.

    Raises
    ------
    BeamInferError
        A bad scheduler address or worker count, an unreachable scheduler, no worker
        (none joined or all lost), another ensemble in ``out_dir`` (without
        ``force``), a batch below 1, or simulations lost.
    """
    t_start = time.time()
    check_session_options(scheduler, n_workers)
    if batch < 1:
        raise BeamInferError(f"--batch must be >= 1, got {batch}")
    if not worker_timeout_s > 0:
        raise BeamInferError(f"worker timeout must be > 0 s, got {worker_timeout_s}")
    out_dir = Path(out_dir)
    discard = _check_out_dir(cfg, out_dir, force)
    done = {} if discard else finished(cfg, out_dir)
    todo = [i for i in range(cfg.n_sims) if i not in done]
    if not todo:
        return [done[i] for i in range(cfg.n_sims)]
    tasks = [[i] for i in todo] if batch == 1 else blocks(cfg.n_sims, batch, todo)
    timeline = Timeline(cfg, t_start)
    name = plugin_name(cfg)
    claimed = False
    # one block per worker at a time: a block queued behind a slow one (a new program
    # compiled) would wait there while another worker idles at the end
    with dask_session(
        scheduler,
        n_workers=n_workers or min(len(tasks), os.cpu_count() or 1),
        dashboard_address=dashboard_address,
        threads_per_worker=threads_per_worker,
        connect_timeout_s=connect_timeout_s,
        worker_timeout_s=worker_timeout_s,
        worker_saturation=1.0,
    ) as session:
        client, where = session.client, session.where
        timeline.mark("cluster_ready_s")
        if batch > 1 and one_fit_per_program(client, nuts_batch):
            tasks = blocks(cfg.n_sims, batch, todo, tail=True)
        session.register(RunnerPlugin(cfg), name)
        kw = dict(pure=False, retries=retries)
        if batch == 1:
            pending = {
                client.submit(run_on_worker, name, t[0], key=f"{name}-{t[0]}", **kw) for t in tasks
            }
        else:
            pending = {
                client.submit(
                    run_block_on_worker,
                    name,
                    t,
                    nuts_batch,
                    batch,
                    key=f"{name}-b{batch}-{t[0]}",
                    **kw,
                )
                for t in tasks
            }
        wanted = set(todo)
        timeline.mark("submitted_s")
        bar = tqdm(total=cfg.n_sims, initial=len(done), desc="simulations", disable=not progress)

        def on_result(fut, recs) -> None:
            nonlocal claimed
            if not claimed:
                _claim_out_dir(cfg, out_dir, discard)
                claimed = True
            recs = [recs] if isinstance(recs, dict) else recs
            timeline.arrived(fut.key, recs)
            for rec in recs:
                if rec["index"] not in wanted:  # a finished member of a rerun block
                    continue
                wanted.discard(rec["index"])
                write_json_atomic(result_path(out_dir, rec["index"]), rec)
                done[rec["index"]] = rec
                bar.update(1)

        lost = collect(
            client,
            pending,
            on_result,
            where=where,
            worker_timeout_s=worker_timeout_s,
            unfinished=lambda: (
                f"{len(wanted)} simulation(s) unfinished ({len(done)} saved in {out_dir}; "
                "rerun to finish)"
            ),
            bar=bar,
        )
        bar.close()
        if claimed:
            timeline.write(out_dir / TIMELINE)
        if lost:
            raise BeamInferError(
                f"{len(wanted)} simulation(s) lost (the others are saved in {out_dir}; "
                f"rerun to retry them); first: {lost[0]}"
            )
    return [done[i] for i in range(cfg.n_sims)]
