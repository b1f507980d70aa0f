"""The products of ``beaminfer compare``: compare.csv and compare.json, written atomically."""

from __future__ import annotations

import json
import math
from pathlib import Path

from beaminfer.formats.files import atomic_group, refuse_existing, sha256_file
from beaminfer.formats.provenance import version_record
from beaminfer.products.compare.compute import (
    CONSTANT_RING_NATS,
    DSE_FACTOR,
    PARETO_K_MAX,
    Comparison,
    compare_posteriors,
)
from beaminfer.products.compare.read import read_posteriors

#: The files :func:`write_compare` writes.
OUTPUT_NAMES = ("compare.csv", "compare.json")


def _jsonable(value):
    if isinstance(value, bool | str) or value is None:
        return value
    value = float(value)
    return value if math.isfinite(value) else None


def compare_record(comparison: Comparison, paths) -> dict:
    """The JSON record: version, inputs with sha256, the table, Pareto k, selection.

    Parameters
    ----------
    comparison : Comparison
        The result of :func:`~beaminfer.products.compare.compute.compare_posteriors`.
    paths : dict
        name -> the posterior file it was read from.

    Returns
    -------
    dict
        ``beaminfer_version``, ``inputs`` (name, path, sha256), ``method``,
        ``models`` (one record per table row, best first), ``pareto_k`` (per ring),
        ``selected``, ``rule`` and ``agreement`` (the derived-product check behind the
        choice: :func:`~beaminfer.products.compare.compute.choose`).
    """
    models = []
    for name, row in comparison.table.iterrows():
        rec = {"name": str(name)}
        rec.update({k: _jsonable(v) for k, v in row.items()})
        rec["warning"] = bool(row["warning"])
        models.append(rec)
    return {
        **version_record(),
        "inputs": [{"name": n, "path": str(p), "sha256": sha256_file(p)} for n, p in paths.items()],
        "method": "PSIS-LOO, leave one ring out (arviz.loo, arviz.compare, stacking weights)",
        "dse_factor": DSE_FACTOR,
        "pareto_k_max": PARETO_K_MAX,
        "constant_ring_nats": CONSTANT_RING_NATS,
        "models": models,
        "pareto_k": comparison.pareto_k,
        "selected": comparison.selected,
        "rule": comparison.rule,
        "agreement": comparison.agreement,
    }


def write_compare(comparison: Comparison, paths: dict, out_dir, *, force: bool = True):
    """Write compare.csv (the table) and compare.json (:func:`compare_record`) together.

    Parameters
    ----------
    comparison : Comparison
        The comparison.
    paths : dict
        name -> posterior file.
    out_dir : path-like
        The folder (made if missing).
    force : bool
        Overwrite existing files; False refuses them before writing anything.

    Returns
    -------
    list of Path
        The two files.
    """
    out = Path(out_dir)
    targets = [out / n for n in OUTPUT_NAMES]
    refuse_existing(targets, force)
    out.mkdir(parents=True, exist_ok=True)
    table = comparison.table.copy()
    table.index.name = "model"
    record = compare_record(comparison, paths)
    with atomic_group(targets, force=force) as tmps:
        tmps[0].write_text(table.to_csv())
        tmps[1].write_text(json.dumps(record, indent=2) + "\n")
    return targets


def compare_files(posteriors, out_dir, *, force: bool = False):
    """Read posterior files, compare them and write compare.csv and compare.json.

    Parameters
    ----------
    posteriors : sequence of path-like
        Two or more ``posterior_<model>.nc`` files of the same TODs.
    out_dir : path-like
        Output folder.
    force : bool
        Overwrite existing outputs (refused before any work otherwise).

    Returns
    -------
    tuple
        ``(Comparison, [csv path, json path])``.
    """
    refuse_existing([Path(out_dir) / n for n in OUTPUT_NAMES], force)
    read = read_posteriors(posteriors)
    comparison = compare_posteriors([(name, idata) for name, idata, _ in read])
    paths = {name: p for name, _, p in read}
    return comparison, write_compare(comparison, paths, out_dir, force=force)
