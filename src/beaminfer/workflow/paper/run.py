"""``beaminfer paper``'s one library call: compare, then write the three outputs."""

from __future__ import annotations

from pathlib import Path

from beaminfer.formats.files import refuse_existing
from beaminfer.workflow.paper.compute import compare
from beaminfer.workflow.paper.output import NAMES, write_outputs


def paper_products(out_dir, models_dir="models", *, quick=False, force=False, progress=print):
    """Reproduce the paper's Tables 1 and 2 and write the comparison to ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Output folder for ``paper.html``, ``paper.csv``, ``paper.json``.
    models_dir : path-like
        The folder of the paper scenarios (``models/`` of the repository).
    quick : bool
        Table 1 and the Jupiter I elliptical row of Table 2 only.
    force : bool
        Overwrite existing outputs (otherwise refused before any work).
    progress : callable
        Called with one line per step.

    Returns
    -------
    list of Path
        The written files.
    """
    out_dir = Path(out_dir)
    refuse_existing([out_dir / n for n in NAMES], force)
    rows = compare(models_dir, quick=quick, progress=progress)
    return write_outputs(out_dir, rows, models=str(models_dir), quick=quick, force=force)
