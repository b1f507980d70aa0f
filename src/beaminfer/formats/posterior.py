"""The posterior file: an ArviZ InferenceData in netCDF (h5netcdf engine).

Groups ``posterior`` (the natural and reported parameters, on ``chain`` and
``draw``), ``sample_stats``, ``observed_data`` and ``log_likelihood``; the
``posterior`` group's attributes record the model, the input TOD files, the
transits' planets, events and mean distances, the seeds and the scenario text.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_path


class PosteriorError(BeamInferError):
    """A posterior file is missing, unreadable or lacks what its reader needs."""


def write_posterior(idata, path, *, force: bool = True) -> Path:
    """Write an InferenceData atomically as netCDF.

    Parameters
    ----------
    idata : arviz.InferenceData
        The posterior and its groups.
    path : path-like
        Where to write it.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    with atomic_path(path, force=force) as tmp:
        idata.to_netcdf(str(tmp), engine="h5netcdf")
    return Path(path)


def read_posterior(path):
    """Read a posterior file whole into memory.

    Parameters
    ----------
    path : path-like
        An ArviZ netCDF file with a ``posterior`` group.

    Returns
    -------
    arviz.InferenceData
        Every group of the file, loaded (no file handle left open).

    Raises
    ------
    PosteriorError
        The file is missing, unreadable or has no ``posterior`` group.
    """
    import arviz as az

    p = Path(path)
    if not p.is_file():
        raise PosteriorError(f"posterior file not found: {p}")
    try:
        with az.rc_context({"data.load": "eager"}):
            idata = az.from_netcdf(str(p), engine="h5netcdf")
    except Exception as exc:  # h5py/netCDF raise many types for a bad file
        raise PosteriorError(
            f"{p}: not an ArviZ posterior netCDF file with a 'posterior' group "
            f"({type(exc).__name__})"
        ) from exc
    if "posterior" not in idata.groups():
        raise PosteriorError(
            f"{p}: not an ArviZ posterior netCDF file with a 'posterior' group (no such group)"
        )
    return idata


def attr_list(value) -> list:
    """A posterior attribute as a list (netCDF stores a one-element list as a scalar).

    Parameters
    ----------
    value : str, array, sequence or scalar
        The attribute as read back.

    Returns
    -------
    list
        Its elements.
    """
    if isinstance(value, str):
        return [value]
    if isinstance(value, np.ndarray):
        return np.atleast_1d(value).tolist()
    if isinstance(value, list | tuple):
        return list(value)
    return [value]


def input_files(attrs, base) -> list[Path | None]:
    """The input TOD files a posterior names, found where recorded or beside the posterior.

    Parameters
    ----------
    attrs : mapping
        The ``posterior`` group's attributes (``files``).
    base : path-like
        The posterior's folder: a run directory that moved still finds its TODs.

    Returns
    -------
    list of Path or None
        One entry per recorded file; None where it is found nowhere.
    """
    base = Path(base)
    out = []
    for name in attr_list(attrs.get("files", [])):
        cands = (Path(str(name)), base / str(name), base / Path(str(name)).name)
        out.append(next((c for c in cands if c.is_file()), None))
    return out
