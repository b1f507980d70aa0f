"""The products of the inference and of a run directory: their names, writers and readers.

JSON products (fit, summary, Fisher bounds, posterior predictive check) open
with the package version; the fit, summary and Fisher products record their
input TODs (:func:`beaminfer.formats.provenance.inputs_record`). The MAP model
product holds, per transit, the data and the model signal at the MAP, so that
the report draws the transit maps without rebuilding a model.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_path, write_json_atomic, write_text_atomic
from beaminfer.formats.provenance import version_attrs, version_record

#: The run directory's manifest (files, steps, checksums).
MANIFEST = "manifest.json"
#: The run directory's copy of its scenario.
SCENARIO_COPY = "scenario.toml"
#: The posterior predictive check of a run.
PPC = "ppc.json"
#: The run report.
REPORT = "report.html"
MAP_MODEL_FORMAT = "beaminfer-map-model"


class ProductError(BeamInferError):
    """A product file is missing or unreadable."""


def product_stem(model: str, pointing: bool = False, smearing: bool = False) -> str:
    """The name stem of a fit's products: the model, then ``_pointing``, ``_smearing``.

    Parameters
    ----------
    model : str
        The beam model (``"elliptical"`` or ``"circular"``).
    pointing, smearing : bool
        Whether the fit models pointing offsets and rotation smearing.

    Returns
    -------
    str
        E.g. ``"elliptical_pointing"``.
    """
    return f"{model}{'_pointing' if pointing else ''}{'_smearing' if smearing else ''}"


def sample_paths(out_dir, stem: str) -> dict[str, Path]:
    """The files the sample step writes, keyed by product.

    Parameters
    ----------
    out_dir : path-like
        Output folder.
    stem : str
        :func:`product_stem` of the fit.

    Returns
    -------
    dict of Path
        ``posterior``, ``summary`` (CSV), ``summary_json``, ``fit``, ``fisher``,
        ``map_model`` (the MAP model signal per transit).
    """
    d = Path(out_dir)
    return {
        "posterior": d / f"posterior_{stem}.nc",
        "summary": d / f"summary_{stem}.csv",
        "summary_json": d / f"summary_{stem}.json",
        "fit": d / f"fit_{stem}.json",
        "fisher": d / f"fisher_{stem}.json",
        "map_model": d / f"map_model_{stem}.nc",
    }


def fit_path(out_dir, stem: str) -> Path:
    """The fit JSON of :func:`sample_paths` (what ``beaminfer fit`` writes alone).

    Parameters
    ----------
    out_dir : path-like
        Output folder.
    stem : str
        :func:`product_stem` of the fit.

    Returns
    -------
    Path
        ``out_dir/fit_<stem>.json``.
    """
    return sample_paths(out_dir, stem)["fit"]


def jsonable(obj):
    """A JSON-ready copy: ``_``-prefixed keys dropped, numpy scalars unwrapped, nan -> None.

    Parameters
    ----------
    obj : dict, list, tuple or scalar
        A product record.

    Returns
    -------
    object
        The same structure with plain Python values.
    """
    if isinstance(obj, Mapping):
        return {k: jsonable(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_fit(path, result, inputs: list[dict], table: str, *, force=True) -> Path:
    """Write a MAP fit (``fit_map``'s result) with its inputs and text table.

    Parameters
    ----------
    path : path-like
        The fit JSON.
    result : Mapping
        The fit (:class:`beaminfer.infer.record.FitRecord`; ``_``-prefixed entries are
        not written).
    inputs : list of dict
        :func:`~beaminfer.formats.provenance.inputs_record` of its transits.
    table : str
        The Table-2-like text table.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    rec = {**version_record(), **jsonable(result)}
    rec["inputs"] = inputs
    rec["table"] = table
    return write_json_atomic(path, rec, force=force)


def write_summary(df, diag: dict, info: dict, header: dict, csv_path, json_path, *, force=True):
    """Write the posterior summary as CSV (ArviZ's table) and JSON (with diagnostics).

    Parameters
    ----------
    df : pandas.DataFrame
        ArviZ summary, one row per parameter.
    diag : dict
        Divergences, max R-hat, min ESS.
    info : dict
        The sampler's ``seed``, ``chains``, ``draws``, ``warmup``, ``timing`` and, where
        known, ``likelihood`` (in words).
    header : dict
        ``model``, ``pointing`` and ``inputs``, written after the version.
    csv_path, json_path : path-like
        The two files.
    force : bool
        Overwrite existing files.

    Returns
    -------
    tuple of Path
        ``(csv_path, json_path)``.
    """
    write_text_atomic(csv_path, df.to_csv(), force=force)
    rec = {
        **version_record(),
        **header,
        **{k: info[k] for k in ("seed", "chains", "draws", "warmup", "timing")},
        **({"likelihood": info["likelihood"]} if "likelihood" in info else {}),
        "diagnostics": diag,
        "parameters": {idx: {c: float(df.loc[idx, c]) for c in df.columns} for idx in df.index},
    }
    write_json_atomic(json_path, jsonable(rec), force=force)
    return Path(csv_path), Path(json_path)


def write_fisher(path, fisher: dict, header: dict, *, force=True) -> Path:
    """Write the Fisher (Cramer-Rao) bounds at the MAP.

    Parameters
    ----------
    path : path-like
        The Fisher JSON.
    fisher : dict
        ``reported`` and ``natural`` bounds (``fisher_bounds``).
    header : dict
        ``model``, ``pointing`` and ``inputs``.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    rec = {
        **version_record(),
        "model": header["model"],
        "pointing": header["pointing"],
        "at": "MAP",
        "inputs": header["inputs"],
        "reported": fisher["reported"],
        "natural": fisher["natural"],
    }
    return write_json_atomic(path, rec, force=force)


def write_ppc(path, result: dict, *, force=True) -> Path:
    """Write a posterior predictive check (``beaminfer.infer.ppc.ppc``'s result).

    Parameters
    ----------
    path : path-like
        The PPC JSON.
    result : dict
        The check's statistics and per-draw chi2 values.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    return write_json_atomic(path, {**version_record(), **result}, force=force)


def read_json(path) -> dict:
    """Read a JSON product.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    dict
        Its content.

    Raises
    ------
    ProductError
        The file is missing or not valid JSON.
    """
    p = Path(path)
    if not p.is_file():
        raise ProductError(f"product not found: {p}")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ProductError(f"{p}: not valid JSON ({exc})") from exc


def read_csv_rows(path) -> list[list[str]]:
    """Read a CSV product as rows of strings (the header first).

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    list of list of str
        Its rows.
    """
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def write_map_model(path, transits, signals, truth: dict | None, *, force=True) -> Path:
    """Write the data and the MAP model signal of each transit (netCDF).

    Parameters
    ----------
    path : path-like
        The file.
    transits : sequence of TransitData
        The fitted transits (their ``event``, ``x_t``, ``y_t``, ``obs_mk``, ``sigma_mk``).
    signals : sequence of arrays
        The model signal at the MAP of each transit, in mK.
    truth : dict or None
        The simulation's true reported parameters, when known.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    import xarray as xr

    idx = np.concatenate([np.full(t.n, i, dtype=np.int32) for i, t in enumerate(transits)])

    def cat(values):
        return ("sample", np.concatenate([np.asarray(v, dtype=float) for v in values]))

    ds = xr.Dataset(
        {
            "transit": ("sample", idx),
            "x_t": cat(t.x_t for t in transits),
            "y_t": cat(t.y_t for t in transits),
            "obs_mk": cat(t.obs_mk for t in transits),
            "model_mk": cat(signals),
            "sigma_mk": ("transit_id", np.array([t.sigma_mk for t in transits], dtype=float)),
            "event": ("transit_id", np.array([str(t.event) for t in transits], dtype=object)),
        }
    )
    ds.attrs.update(
        {"format": MAP_MODEL_FORMAT, **version_attrs(), "truth_json": json.dumps(truth)}
    )
    with atomic_path(path, force=force) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return Path(path)


def read_map_model(path) -> tuple[list[dict], dict | None]:
    """Read a :func:`write_map_model` file.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    transits : list of dict
        Per transit: ``event``, ``x_t``, ``y_t``, ``obs_mk``, ``model_mk``, ``sigma_mk``.
    truth : dict or None
        The true reported parameters, when the data were simulated.

    Raises
    ------
    ProductError
        The file is missing or not a MAP model product.
    """
    import xarray as xr

    p = Path(path)
    if not p.is_file():
        raise ProductError(f"product not found: {p}")
    try:
        ds = xr.load_dataset(p, engine="h5netcdf")
    except Exception as exc:  # h5py/netCDF raise many types for a corrupt file
        raise ProductError(f"{p}: not a readable netCDF file ({type(exc).__name__})") from exc
    if ds.attrs.get("format") != MAP_MODEL_FORMAT:
        raise ProductError(f"{p}: not a beaminfer MAP model product")
    which = ds["transit"].values
    out = []
    for i, (event, sigma) in enumerate(zip(ds["event"].values, ds["sigma_mk"].values, strict=True)):
        sel = which == i
        rec = {k: ds[k].values[sel] for k in ("x_t", "y_t", "obs_mk", "model_mk")}
        out.append({"event": str(event), "sigma_mk": float(sigma), **rec})
    return out, json.loads(str(ds.attrs["truth_json"]))
