"""``beaminfer validate``'s library side: run (or finish) an ensemble on Dask, then its page."""

from __future__ import annotations

from beaminfer.products.calibration.config import EnsembleConfig
from beaminfer.report.validation import summary_text, write_report


def validate(
    cfg: EnsembleConfig,
    out_dir,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    force: bool = False,
    **cluster,
) -> dict:
    """Run (or finish) an ensemble on Dask and write its report.

    Parameters
    ----------
    cfg : EnsembleConfig
        The ensemble.
    out_dir : path-like
        Its folder: results in ``sims/``, the report in :data:`REPORT_FILES`.
    scheduler, n_workers, progress, force
        As :func:`~beaminfer.workflow.validate.ensemble.run_ensemble` takes them.
    **cluster
        ``dashboard_address``, ``worker_timeout_s``, ``retries``, ``threads_per_worker``:
        passed on to
        :func:`~beaminfer.workflow.validate.ensemble.run_ensemble`.

    Returns
    -------
    dict
        The summary of :func:`analyse`.
    """
    from beaminfer.workflow.validate.ensemble import run_ensemble

    results = run_ensemble(
        cfg,
        out_dir,
        scheduler=scheduler,
        n_workers=n_workers,
        progress=progress,
        force=force,
        **cluster,
    )
    return write_report(cfg, results, out_dir)


__all__ = ["summary_text", "validate"]
