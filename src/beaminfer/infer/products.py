"""Files the inference writes: fit JSON, posterior netCDF, summary CSV/JSON, Fisher JSON.

Every file is written atomically and carries the package version, the model,
the input TOD files (with checksums) and the seeds.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.config.scenario import Priors, loads
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_path, sha256_file, write_json_atomic, write_text_atomic
from beaminfer.formats.tod import load_transits
from beaminfer.infer.models import BeamModel


def enable_compile_cache() -> None:
    """JAX's persistent compilation cache and the traced NUTS programs in the user's cache
    folder (:func:`beaminfer.runtime.cache_root`)."""
    from beaminfer.infer.programs import set_cache_dir
    from beaminfer.runtime import enable_compile_cache as enable_jax_cache

    root = enable_jax_cache()
    if root is not None:
        set_cache_dir(root / "programs")


def priors_for(transits, scenario_path: str | None) -> Priors:
    """Priors from --scenario, else from the scenario text carried by the TOD, else defaults."""
    if scenario_path:
        from beaminfer.config.scenario import load

        return load(scenario_path).priors
    text = str(transits[0].attrs.get("scenario_toml", ""))
    return loads(text, "<TOD scenario>").priors if text else Priors()


def build_model(tods, kind: str, *, pointing=False, smearing=False, scenario=None) -> BeamModel:
    transits = load_transits(tods)
    planets = {t.planet for t in transits}
    if len(planets) > 1:
        raise BeamInferError(f"a joint fit shares one beam and one planet; got {sorted(planets)}")
    return BeamModel(
        kind, transits, priors=priors_for(transits, scenario), pointing=pointing, smearing=smearing
    )


def inputs_record(model: BeamModel) -> list[dict]:
    return [
        {
            "path": t.path,
            "sha256": sha256_file(t.path),
            "seed": int(t.attrs.get("seed", -1)),
            "scenario": str(t.attrs.get("scenario_name", "")),
        }
        for t in model.transits
    ]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_fit(result: dict, model: BeamModel, path, table: str, *, force=True) -> Path:
    rec = _jsonable(result)
    rec["inputs"] = inputs_record(model)
    rec["table"] = table
    return write_json_atomic(path, rec, force=force)


def write_posterior(idata, path, *, force=True) -> Path:
    with atomic_path(path, force=force) as tmp:
        idata.to_netcdf(str(tmp), engine="h5netcdf")
    return Path(path)


def write_summary(
    df, diag: dict, model: BeamModel, info: dict, csv_path, json_path, *, force=True
) -> tuple[Path, Path]:
    write_text_atomic(csv_path, df.to_csv(), force=force)
    rec = {
        "beaminfer_version": __version__,
        "model": model.kind,
        "pointing": model.pointing,
        "inputs": inputs_record(model),
        "seed": info["seed"],
        "chains": info["chains"],
        "draws": info["draws"],
        "warmup": info["warmup"],
        "timing": info["timing"],
        "diagnostics": diag,
        "parameters": {idx: {c: float(df.loc[idx, c]) for c in df.columns} for idx in df.index},
    }
    write_json_atomic(json_path, _jsonable(rec), force=force)
    return Path(csv_path), Path(json_path)
