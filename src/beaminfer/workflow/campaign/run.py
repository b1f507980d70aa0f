"""A campaign on Dask: one task per batch of detectors, one result file per detector.

The tasks are planned by :func:`~beaminfer.workflow.campaign.plan.plan_tasks`: detectors
of one channel together, at most ``batch_size`` per task, sized by estimated cost and
submitted the costliest first (Dask priority), so that the long tasks start first.

A worker plugin gives every worker its own
:class:`~beaminfer.workflow.campaign.compute.DetectorRunner` (mission geometry and traced
programs built once per worker). Results come back to this process, which writes each
detector's ``detectors/<name>.json`` atomically as it arrives (workers need no shared
file system, except to read imported TODs). A rerun skips every detector whose file
carries the same input hash (:meth:`CampaignConfig.input_hash`); a task whose worker
dies is rescheduled by Dask and its detectors written once, when it finishes. The
Dask session is :func:`beaminfer.workflow.dask_session.dask_session` (the validation
ensemble's), the wait-and-collect loop :func:`beaminfer.workflow.dask_tasks.collect`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from distributed import WorkerPlugin
from tqdm.auto import tqdm

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_json_atomic
from beaminfer.formats.names import inside, safe_name
from beaminfer.workflow.campaign.compute import CampaignConfig, DetectorRunner
from beaminfer.workflow.campaign.plan import plan_tasks
from beaminfer.workflow.campaign.tods import read_detector_tods
from beaminfer.workflow.dask_session import (
    DASHBOARD_ADDRESS,
    WORKER_TIMEOUT_S,
    check_session_options,
    dask_session,
)
from beaminfer.workflow.dask_tasks import collect


class CampaignPlugin(WorkerPlugin):
    """Dask worker plugin holding the worker's :class:`DetectorRunner` of one campaign."""

    def __init__(self, cfg: CampaignConfig, name: str):
        self.cfg = cfg
        self.name = name
        self.runner: DetectorRunner | None = None

    def setup(self, worker) -> None:
        """Give the worker its runner (nothing is built until the first detector)."""
        self.runner = DetectorRunner(self.cfg)

    def teardown(self, worker) -> None:
        """Drop the runner."""
        self.runner = None


def run_on_worker(name: str, detectors: list) -> list[dict]:
    """Dask task: run ``detectors`` with this worker's runner of plugin ``name``."""
    from distributed import get_worker

    return get_worker().plugins[name].runner.run(detectors)


def result_path(out_dir, name: str) -> Path:
    """Where detector ``name``'s result is kept: ``out_dir/detectors/<name>.json``."""
    folder = Path(out_dir) / "detectors"
    return inside(folder, folder / f"{safe_name(name, 'detector name')}.json")


def finished(cfg: CampaignConfig, out_dir) -> dict[str, dict]:
    """Results on disk whose input hash matches this campaign's, by detector name."""
    out = {}
    for det in cfg.focal_plane.detectors:
        p = result_path(out_dir, det.name)
        if not p.is_file():
            continue
        try:
            rec = json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):  # pragma: no cover - atomic writes
            continue
        if rec.get("input_hash") == cfg.input_hash(det):
            out[det.name] = rec
    return out


def run_campaign(
    cfg: CampaignConfig,
    out_dir,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    batch_size: int = 1,
    progress: bool = True,
    retries: int = 2,
    dashboard_address: str | None = DASHBOARD_ADDRESS,
    worker_timeout_s: float = WORKER_TIMEOUT_S,
    connect_timeout_s: float = 30.0,
) -> list[dict]:
    """Run (or finish) the campaign in ``out_dir``; every detector's result, in plane order.

    Parameters
    ----------
    cfg : CampaignConfig
        The campaign.
    out_dir : path-like
        Its folder (``detectors/`` holds one JSON per detector).
    scheduler : str, optional
        Address ``tcp://HOST:PORT`` of a running Dask scheduler; None starts a
        LocalCluster (loopback only) of one single-threaded worker per core.
    n_workers : int, optional
        LocalCluster workers (None or 0: one per core, at most one per batch).
    batch_size : int
        Detectors per task (fitted together by the engine).
    progress : bool
        A progress bar over detectors.
    retries : int
        Retries of a task that raises.
    dashboard_address : str or None
        The LocalCluster's dashboard; None switches it off.
    worker_timeout_s : float
        Seconds without any worker before giving up.
    connect_timeout_s : float
        Seconds to try to reach the scheduler.

    Returns
    -------
    list of dict
        Every detector's result.

    Raises
    ------
    BeamInferError
        A bad scheduler address or option, an unreachable scheduler, no worker, or
        detectors lost (the others are kept: rerun to finish).
    """
    check_session_options(scheduler, n_workers)
    if batch_size < 1:
        raise BeamInferError(f"--batch must be >= 1, got {batch_size}")
    out_dir = Path(out_dir)
    names = [d.name for d in cfg.focal_plane.detectors]
    done = finished(cfg, out_dir)
    todo = [n for n in names if n not in done]
    if not todo:
        return [done[n] for n in names]
    if cfg.tod_dir:  # every imported TOD checked before anything starts (tods.py)
        by_name, sc = {d.name: d for d in cfg.focal_plane.detectors}, cfg.scenario
        for n in todo:
            read_detector_tods(cfg.tod_dir, by_name[n], sc)

    batches = [b for _, b in plan_tasks(cfg, todo, batch_size)]  # the costliest first

    plugin = (
        "beaminfer-campaign-"
        + hashlib.sha256(
            json.dumps({**cfg.settings(), "tod_dir": cfg.tod_dir}, sort_keys=True).encode()
            + cfg.focal_plane_toml.encode()
        ).hexdigest()[:16]
    )
    with dask_session(
        scheduler,
        n_workers=n_workers or min(len(batches), os.cpu_count() or 1),
        dashboard_address=dashboard_address,
        connect_timeout_s=connect_timeout_s,
        worker_timeout_s=worker_timeout_s,
    ) as session:
        client, where = session.client, session.where
        session.register(CampaignPlugin(cfg, plugin), plugin)
        pending = {
            client.submit(
                run_on_worker,
                plugin,
                b,
                key=f"{plugin}-{b[0]}",
                pure=False,
                retries=retries,
                priority=len(batches) - rank,  # Dask runs higher priorities first
            )
            for rank, b in enumerate(batches)
        }
        bar = tqdm(total=len(names), initial=len(done), desc="detectors", disable=not progress)

        def write(_fut, recs) -> None:
            for rec in recs:
                if rec["name"] in done:  # pragma: no cover - one key per batch
                    continue
                result_path(out_dir, rec["name"]).parent.mkdir(parents=True, exist_ok=True)
                write_json_atomic(result_path(out_dir, rec["name"]), rec)
                done[rec["name"]] = rec
                bar.update(1)

        lost = collect(
            client,
            pending,
            write,
            where=where,
            worker_timeout_s=worker_timeout_s,
            unfinished=lambda: (
                f"{len(names) - len(done)} detector(s) unfinished ({len(done)} saved in "
                f"{out_dir}; rerun to finish)"
            ),
            bar=bar,
        )
        bar.close()
        if lost:
            raise BeamInferError(
                f"{len(lost)} task(s) lost (the other detectors are saved in {out_dir}; "
                f"rerun to retry them); first: {lost[0]}"
            )
    return [done[n] for n in names]
