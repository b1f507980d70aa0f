"""The generic exchange format for external TOD (netCDF, docs/ingest.md): read and write.

One detector per file, on a ``sample`` dimension. Global attributes: ``format``
("beaminfer-external-tod"), ``detector``, ``time_scale`` and ``time_epoch``,
``pointing_frame`` ("ecliptic" or "icrs"), ``signal_unit`` (and ``frequency_ghz`` for the
CMB units), ``noise_sigma`` (white rms per sample, in the signal's unit), optionally
``beam_centre_x`` / ``beam_centre_y``, ``planet_light_time`` / ``planet_aberration`` and
``sample_rate_hz`` and ``fwhm_arcmin`` (the nominal beam FWHM, for the import's radius
cut). Variables: ``time`` (s since the epoch), the pointing as
``quaternion`` (sample, 4; scalar last, detector to sky) or ``theta`` / ``phi`` / ``psi``
(rad), ``signal``, optionally ``flags``, ``spacecraft_position_km`` (sample, 3;
barycentric), ``ring`` and ``spin_axis`` (sample, 3).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats import columns
from beaminfer.formats.files import atomic_path, sha256_file
from beaminfer.formats.names import safe_name
from beaminfer.ingest import quaternions as quat
from beaminfer.ingest.external import ExternalTOD
from beaminfer.ingest.frames import check_frame, to_ecliptic_quat, to_ecliptic_vectors
from beaminfer.ingest.timescale import to_jd_tdb
from beaminfer.ingest.units import to_mk_rj_factor

FORMAT_NAME = "beaminfer-external-tod"
FORMAT_VERSION = 1
#: Attributes every file must state.
REQUIRED_ATTRS = ("detector", "time_scale", "time_epoch", "signal_unit", "noise_sigma")


def _flag(attrs, key: str, default: bool) -> bool:
    value = attrs.get(key, default)
    if isinstance(value, (str, bytes)):
        return str(value).lower() in ("1", "true", "yes")
    return bool(value)


def _pointing(ds, where: str, n: int) -> np.ndarray:
    if "quaternion" in ds:
        q = columns.column(ds["quaternion"].values, "quaternion", where, length=n, width=4)
        norm = np.linalg.norm(q, axis=-1)
        if not np.all(np.isfinite(norm)) or np.any(np.abs(norm - 1.0) > 1e-6):
            raise BeamInferError(f"{where}: variable 'quaternion' holds non-unit or NaN values")
        return q / norm[:, None]
    if all(k in ds for k in ("theta", "phi", "psi")):
        ang = [
            columns.column(ds[k].values, k, where, length=n)
            * columns.unit_factor(ds[k].attrs.get("units"), "angle_rad", where, k)
            for k in ("theta", "phi", "psi")
        ]
        return quat.from_angles(*ang)
    raise BeamInferError(
        f"{where}: no pointing: the file needs 'quaternion' (sample, 4) or 'theta', 'phi', 'psi'"
    )


def flag_nonfinite(values: np.ndarray, flags: np.ndarray, name: str, where: str) -> np.ndarray:
    """``flags`` with the samples where ``values`` is NaN/inf flagged, and said on stderr.

    A data gap (a NaN signal) is flagged rather than refused, and the count is said, so
    that no sample is lost without a word.
    """
    bad = ~np.isfinite(values)
    n_bad = int(bad.sum())
    if n_bad:
        print(
            f"{where}: {n_bad} of {values.size} samples of {name!r} are NaN/inf: flagged",
            file=sys.stderr,
        )
    return np.where(bad, 1, flags).astype(np.uint8)


def read_generic(path, detector: str | None = None) -> ExternalTOD:
    """Read a generic external TOD file (see the module docstring and docs/ingest.md).

    Parameters
    ----------
    path : path-like
        The netCDF file.
    detector : str, optional
        The detector asked for; must match the file's ``detector`` attribute.

    Returns
    -------
    ExternalTOD

    Raises
    ------
    BeamInferError
        One line naming the first problem: unreadable file, missing attribute, frame or
        pointing, unknown unit or time scale, wrong detector, NaN times.
    """
    import xarray as xr

    p = Path(path)
    where = str(p)
    if not p.is_file():
        raise BeamInferError(f"input file not found: {p}")
    try:
        ds = xr.load_dataset(p, engine="h5netcdf")
    except Exception as exc:  # h5py/netCDF raise many types for a bad file
        raise BeamInferError(f"{p}: not a readable netCDF file ({type(exc).__name__})") from exc
    a = ds.attrs
    if a.get("format") != FORMAT_NAME:
        raise BeamInferError(f"{p}: not a {FORMAT_NAME} file (attribute 'format')")
    check_frame(a.get("pointing_frame"), where)
    for key in REQUIRED_ATTRS:
        if key not in a:
            raise BeamInferError(f"{p}: missing attribute {key!r}")
    name = safe_name(a["detector"], f"{p}: detector name")
    if detector is not None and detector != name:
        raise BeamInferError(f"{p}: detector {detector!r} not in the file (it holds {name!r})")
    for v in ("time", "signal"):
        if v not in ds:
            raise BeamInferError(f"{p}: missing variable {v!r}")
    t_factor = columns.unit_factor(ds["time"].attrs.get("units"), "time_s", where, "time")
    t = columns.sample_times(ds["time"].values, "time", where) * t_factor
    n = t.size
    q = _pointing(ds, where, n)
    frame = str(a["pointing_frame"]).lower()
    unit = str(a["signal_unit"])
    freq = None
    if "frequency_ghz" in a:
        freq = columns.number(a["frequency_ghz"], "frequency_ghz", where, minimum=0.0)
    factor = to_mk_rj_factor(unit, freq, where)
    jd, jd0 = to_jd_tdb(a["time_epoch"], a["time_scale"], t, where)
    signal = columns.column(ds["signal"].values, "signal", where, length=n, finite=False) * factor
    flags = np.zeros(n, np.uint8)
    if "flags" in ds:
        flags = columns.column(ds["flags"].values, "flags", where, length=n).astype(np.uint8)
    flags = flag_nonfinite(signal, flags, "signal", where)
    sigma = columns.number(a["noise_sigma"], "noise_sigma", where, minimum=0.0) * factor
    pos = spin = ring = None
    if "spacecraft_position_km" in ds:
        v = ds["spacecraft_position_km"]
        km = columns.unit_factor(v.attrs.get("units"), "distance_km", where, v.name)
        pos = columns.column(v.values, "spacecraft_position_km", where, length=n, width=3)
        pos = to_ecliptic_vectors(pos * km, frame)
    if "ring" in ds and "spin_axis" in ds:
        ring = columns.column(ds["ring"].values, "ring", where, length=n).astype(np.int64)
        spin = columns.column(ds["spin_axis"].values, "spin_axis", where, length=n, width=3)
        spin = to_ecliptic_vectors(spin, frame)
    if "sample_rate_hz" in a:
        rate = columns.number(a["sample_rate_hz"], "sample_rate_hz", where, minimum=0.0)
    else:
        rate = 1.0 / float(np.median(np.diff(t))) if n > 1 else 1.0
    return ExternalTOD(
        source=where,
        detector=name,
        jd_tdb=jd,
        jd_epoch_tdb=jd0,
        time_s=t,
        quat=to_ecliptic_quat(q, frame),
        signal_mk=np.where(np.isfinite(signal), signal, 0.0),
        flags=flags,
        noise_sigma_mk=sigma,
        beam_centre=(float(a.get("beam_centre_x", 0.0)), float(a.get("beam_centre_y", 0.0))),
        sc_pos_km=pos,
        ring=ring,
        spin_axis=spin,
        light_time=_flag(a, "planet_light_time", True),
        aberration=_flag(a, "planet_aberration", True),
        sample_rate_hz=rate,
        time_epoch=a["time_epoch"],
        time_scale=str(a["time_scale"]).upper(),
        fwhm_arcmin=float(a.get("fwhm_arcmin", 0.0)),
        provenance={
            "import_format": "generic",
            "import_source": p.name,
            "import_source_sha256": sha256_file(p),
            "import_detector": name,
            "import_pointing_frame": frame,
            "import_pointing": "quaternion" if "quaternion" in ds else "theta_phi_psi",
            "import_time_scale": str(a["time_scale"]).upper(),
            "import_time_epoch": str(a["time_epoch"]),
            "import_signal_unit": unit,
            "import_unit_factor_to_mk_rj": factor,
            "import_frequency_ghz": freq if freq is not None else "",
            "import_spacecraft": "file" if pos is not None else "beaminfer L2 model",
        },
    )


def write_generic(path, data: dict, attrs: dict, *, force: bool = False) -> Path:
    """Write a generic external TOD file atomically.

    Parameters
    ----------
    path : path-like
        The netCDF file to write.
    data : dict
        Variables: ``time`` (s), ``quaternion`` (n, 4) or ``theta``/``phi``/``psi``,
        ``signal``, and the optional ones of the module docstring.
    attrs : dict
        Global attributes (``format`` and ``format_version`` are added).
    force : bool
        Overwrite an existing file.
    """
    import xarray as xr

    second = {4: "quat", 3: "xyz"}
    variables = {}
    for key, value in data.items():
        arr = np.asarray(value)
        dims = ("sample",) if arr.ndim == 1 else ("sample", second[arr.shape[1]])
        variables[key] = (dims, arr)
    ds = xr.Dataset(variables)
    ds.attrs = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, **attrs}
    ds.attrs = {k: (int(v) if isinstance(v, bool) else v) for k, v in ds.attrs.items()}
    with atomic_path(path, force=force) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return Path(path)
