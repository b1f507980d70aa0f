"""The budget of some posterior files, printed and written (what ``beaminfer budget`` does)."""

from __future__ import annotations

from pathlib import Path

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import refuse_existing
from beaminfer.products.budget.compute import budget_from_posteriors
from beaminfer.products.budget.output import OUTPUT_NAMES, format_budget, write_budget


def budget_command(posteriors, out=None, *, force: bool = False, **options) -> list[Path]:
    """Read posteriors, print their T_b budget and write it into ``out``.

    Parameters
    ----------
    posteriors : sequence of path-like
        ArviZ posterior files.
    out : path-like or None
        Output folder; None: beside the first posterior.
    force : bool
        Overwrite existing outputs.
    **options
        Keyword arguments of :func:`~beaminfer.products.budget.compute.tb_budget`.

    Returns
    -------
    list of Path
        ``budget.json``, ``budget.csv``, ``budget_shares.png``.
    """
    out = Path(out) if out is not None else Path(posteriors[0]).parent
    if out.exists() and not out.is_dir():
        raise BeamInferError(f"--out: not a folder: {out}")
    refuse_existing([out / name for name in OUTPUT_NAMES], force)
    result = budget_from_posteriors(posteriors, **options)
    print(format_budget(result), end="")
    return write_budget(result, out, force=force)
