"""The window products of some posterior files: compute and write (``beaminfer window``).

The computation is the one window pipeline (:mod:`beaminfer.products.window.pipeline`);
its combine step picks one model's window (here), the stacked mixture or the envelope of
alternative models (:mod:`beaminfer.products.combine`).
"""

from __future__ import annotations

from pathlib import Path

from beaminfer.products.window.output import check_out, write_window
from beaminfer.products.window.pipeline import CombineStep, WindowResult, window_pipeline


def window_result(posterior_paths, **options) -> WindowResult:
    """The window function of one beam fit's posterior draws (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        Posterior files of one beam fit (pooled: see
        :func:`~beaminfer.products.window.read.read_window_draws`).
    **options
        ``lmax`` (required), ``sidelobe_fraction``, ``sidelobe_rel_error``, ``n_modes``,
        ``seed``, ``sidelobe_beam``: as
        :func:`~beaminfer.products.window.pipeline.window_pipeline`.

    Returns
    -------
    WindowResult
        The bands, the input beam's B_l where known, its check, settings and notes.

    Raises
    ------
    BeamInferError
        Bad options or an unusable posterior.
    """
    return window_pipeline(posterior_paths, None, **options)


def window_products(
    posterior_paths,
    out_dir,
    step: CombineStep | None = None,
    *,
    force: bool = False,
    **options,
) -> list[Path]:
    """Compute a window of posterior draws and write its products.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        The posterior files (one fit's, or one per alternative model).
    out_dir : path-like
        Output folder (made if missing).
    step : CombineStep, optional
        How the models combine (default one model's window; a
        :class:`~beaminfer.products.combine.stacking.StackedModels` or
        :class:`~beaminfer.products.combine.envelope.EnvelopeModels`).
    force : bool
        Overwrite existing outputs (refused before any work otherwise).
    **options
        ``lmax`` and the other keywords of
        :func:`~beaminfer.products.window.pipeline.window_pipeline`.

    Returns
    -------
    list of Path
        ``window.fits``, ``window.csv``, ``window.png``, ``window.txt``,
        ``window.json``.

    Raises
    ------
    BeamInferError
        As :func:`~beaminfer.products.window.pipeline.window_pipeline`; an existing output
        without ``force``; ``out_dir`` not a folder. Nothing is written then.
    """
    out = check_out(out_dir, force)
    result = window_pipeline(posterior_paths, step, **options)
    return write_window(result, out, force=force)
