"""The transit TOD: an xarray Dataset on a ``sample`` dimension, stored as netCDF.

Variables (sample dimension unless noted): ``time_s`` (s since the mission
start, TDB), ``ring`` (pointing-period index since the mission start),
``circle`` (spin circle within the ring; 0 in ring mode), ``spin_phase_rad``,
``x_t`` / ``y_t`` (planet direction cosines in the nominal telescope frame),
``distance_km``, ``signal_mk``, ``noise_mk``, ``total_mk``, ``flags`` (0 =
good), ``jac_x_d1``, ``jac_x_d2``, ``jac_y_d1``, ``jac_y_d2`` (d(x, y) per
radian of spin-axis offset along e1, e2), ``smear_x``, ``smear_y`` (change of
x, y over one sample); on the ``ring_id`` dimension: ``pointing_offset_d1_arcmin``,
``pointing_offset_d2_arcmin`` (the true offsets). Attributes hold the true
parameters, the scenario text (and its SHA-256, ``scenario_sha256``), the
seed, the package version and, once written by :func:`write_tod`, ``data_sha256``:
the :func:`data_checksum` of the data variables, which :func:`read_tod` verifies.

``jac_*`` and ``smear_*`` are optional: a fit needs them only with the pointing
model (``--pointing``) or with smearing (``--smearing``), and then they must be
present and finite (:func:`require_optional`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.errors import TODError
from beaminfer.formats import columns
from beaminfer.formats.files import atomic_path
from beaminfer.formats.provenance import SCENARIO_ATTR, sha256_text, version_attrs

REQUIRED_VARS = ("time_s", "ring", "x_t", "y_t", "distance_km", "total_mk", "flags")
REQUIRED_ATTRS = (
    "planet",
    "noise_sigma_mk",
    "mean_distance_km",
    "x_star_nominal",
    "y_star_nominal",
)
FORMAT_NAME = "beaminfer-transit-tod"
FORMAT_VERSION = 1
#: The attribute holding the SHA-256 of the data variables (:func:`data_checksum`).
CHECKSUM_ATTR = "data_sha256"
#: The attribute holding the SHA-256 of the embedded scenario text.
SCENARIO_SHA_ATTR = "scenario_sha256"
#: The quantity (:data:`beaminfer.formats.columns.UNITS`) of each variable whose ``units``
#: attribute is read: a file in other units is converted, one in unknown units refused.
UNIT_VARS = {
    "time_s": "time_s",
    "distance_km": "distance_km",
    "signal_mk": "temperature_mk",
    "noise_mk": "temperature_mk",
    "total_mk": "temperature_mk",
}
#: The canonical unit of each quantity, written back after a conversion.
CANONICAL_UNITS = {"time_s": "s", "distance_km": "km", "temperature_mk": "mK"}
#: The optional variables of each model option that needs them.
OPTIONAL_VARS = {
    "pointing": ("jac_x_d1", "jac_x_d2", "jac_y_d1", "jac_y_d2"),
    "smearing": ("smear_x", "smear_y"),
}


def data_checksum(ds) -> str:
    """SHA-256 of a TOD's data variables, in a fixed order.

    The variables are taken in sorted name order; for each, its name, dtype,
    shape and C-ordered bytes enter the hash, so a changed value, a dropped or
    added variable and a changed type all change the checksum.

    Parameters
    ----------
    ds : xarray.Dataset
        A TOD Dataset.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256()
    for name in sorted(ds.data_vars):
        values = np.ascontiguousarray(ds[name].values)
        h.update(repr((str(name), values.dtype.str, values.shape)).encode())
        h.update(values.tobytes())
    return h.hexdigest()


def make_dataset(samples, signal_mk, noise_mk, attrs: dict):
    """Assemble the TOD Dataset of one transit."""
    import xarray as xr

    n = samples.jd.size
    flags = np.zeros(n, dtype=np.uint8)
    data = {
        "time_s": (
            "sample",
            (samples.jd - attrs["jd_start_tdb"]) * 86400.0,
            {"units": "s", "long_name": "time since mission start (TDB)"},
        ),
        "ring": ("sample", samples.ring, {"long_name": "pointing period index"}),
        "circle": ("sample", samples.circle, {"long_name": "spin circle within the ring"}),
        "spin_phase_rad": ("sample", samples.spin_phase_rad, {"units": "rad"}),
        "x_t": ("sample", samples.x_t, {"long_name": "planet direction cosine on x_T"}),
        "y_t": ("sample", samples.y_t, {"long_name": "planet direction cosine on y_T"}),
        "distance_km": ("sample", samples.distance_km, {"units": "km"}),
        "signal_mk": ("sample", signal_mk, {"units": "mK", "long_name": "planet signal"}),
        "noise_mk": ("sample", noise_mk, {"units": "mK"}),
        "total_mk": ("sample", signal_mk + noise_mk, {"units": "mK"}),
        "flags": ("sample", flags, {"flag_meanings": "good", "flag_values": 0}),
        "jac_x_d1": ("sample", samples.jac[0], {"units": "1/rad"}),
        "jac_x_d2": ("sample", samples.jac[1], {"units": "1/rad"}),
        "jac_y_d1": ("sample", samples.jac[2], {"units": "1/rad"}),
        "jac_y_d2": ("sample", samples.jac[3], {"units": "1/rad"}),
        "smear_x": ("sample", samples.smear[0]),
        "smear_y": ("sample", samples.smear[1]),
        "pointing_offset_d1_arcmin": ("ring_id", samples.pointing_offset_rad[:, 0] * 10800 / np.pi),
        "pointing_offset_d2_arcmin": ("ring_id", samples.pointing_offset_rad[:, 1] * 10800 / np.pi),
    }
    ds = xr.Dataset(data, coords={"ring_id": samples.ring_ids})
    ds.attrs.update(
        {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            **version_attrs(),
            **attrs,
        }
    )
    if SCENARIO_ATTR in attrs:
        ds.attrs[SCENARIO_SHA_ATTR] = sha256_text(str(attrs[SCENARIO_ATTR]))
    return ds


def _clean_attrs(attrs: dict) -> dict:
    out = {}
    for k, v in attrs.items():
        if isinstance(v, bool):
            out[k] = int(v)
        elif v is None:
            out[k] = ""
        else:
            out[k] = v
    return out


def write_tod(ds, path, *, force: bool = False) -> Path:
    """Write a TOD Dataset atomically as netCDF (h5netcdf engine), with its checksum.

    The attribute ``data_sha256`` is set to :func:`data_checksum` of the data
    written (replacing any the Dataset carried), so that :func:`read_tod` can
    tell an edited or damaged file.
    """
    ds = ds.copy()
    ds.attrs = _clean_attrs(ds.attrs)
    ds.attrs[CHECKSUM_ATTR] = data_checksum(ds)
    with atomic_path(path, force=force) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return Path(path)


def read_tod(path):
    """Read and validate a TOD file; raises TODError naming the problem.

    Besides :func:`check_tod`, the data must match the ``data_sha256`` checksum
    when the file has one (files written before it existed have none and are
    read as they are).
    """
    import xarray as xr

    p = Path(path)
    if not p.is_file():
        raise TODError(f"TOD file not found: {p}")
    try:
        ds = xr.load_dataset(p, engine="h5netcdf")
    except Exception as exc:  # h5py/netCDF raise many types for a corrupt file
        raise TODError(f"{p}: not a readable netCDF TOD file ({type(exc).__name__})") from exc
    if ds.attrs.get("format") != FORMAT_NAME:
        raise TODError(f"{p}: not a beaminfer transit TOD (attribute 'format' missing or wrong)")
    recorded = ds.attrs.get(CHECKSUM_ATTR)
    if recorded is not None:
        try:
            same = str(recorded) == data_checksum(ds)
        except (TypeError, ValueError):  # a variable of an odd type: check_tod names it
            same = True
        if not same:
            raise TODError(
                f"{p}: data do not match their checksum ({CHECKSUM_ATTR}): the file was "
                "edited or damaged after it was written"
            )
    ds = in_canonical_units(ds, p)
    check_tod(ds, p)
    return ds


def in_canonical_units(ds, where):
    """``ds`` with every :data:`UNIT_VARS` variable in its canonical unit (s, km, mK).

    A variable's ``units`` attribute is read: one in other units of its quantity (m or
    au for a distance, K or uK for a temperature, ms ... d for a time) is converted and
    its attribute set to the canonical unit; an unknown unit raises :class:`TODError`.
    A variable without the attribute is taken as in the canonical unit.
    """
    converted = {}
    for name, quantity in UNIT_VARS.items():
        if name not in ds:
            continue
        factor = columns.unit_factor(ds[name].attrs.get("units"), quantity, str(where), name)
        if factor != 1.0:
            values = columns.column(ds[name].values, name, str(where), finite=False)
            attrs = {**ds[name].attrs, "units": CANONICAL_UNITS[quantity]}
            converted[name] = (ds[name].dims, values * factor, attrs)
    if not converted:
        return ds
    ds = ds.copy()
    for name, (dims, values, attrs) in converted.items():
        ds[name] = (dims, values, attrs)
    return ds


def check_tod(ds, where) -> None:
    """Raise TODError naming the first problem of a TOD Dataset (``where``: its origin)."""
    p = where
    if ds.attrs.get("format") != FORMAT_NAME:
        raise TODError(f"{p}: not a beaminfer transit TOD (attribute 'format' missing or wrong)")
    for v in REQUIRED_VARS:
        if v not in ds:
            raise TODError(f"{p}: missing variable {v!r}")
    for a in REQUIRED_ATTRS:
        if a not in ds.attrs:
            raise TODError(f"{p}: missing attribute {a!r}")
    n = ds.sizes.get("sample", 0)
    if n == 0:
        raise TODError(f"{p}: no samples")
    for v in REQUIRED_VARS:
        if ds[v].dims != ("sample",):
            raise TODError(f"{p}: variable {v!r} has dimensions {ds[v].dims}, expected (sample,)")
        columns.column(ds[v].values, v, str(p), length=n)
    for name, quantity in UNIT_VARS.items():
        if (
            name in ds
            and columns.unit_factor(ds[name].attrs.get("units"), quantity, str(p), name) != 1.0
        ):
            raise TODError(
                f"{p}: variable {name!r} is in {ds[name].attrs['units']!r}, not "
                f"{CANONICAL_UNITS[quantity]!r} (read the file with read_tod, which converts)"
            )
    columns.sample_times(ds["time_s"].values, "time_s", str(p))
    distance = ds["distance_km"].values
    if np.any(distance <= 0):
        raise TODError(f"{p}: variable 'distance_km' has {int(np.sum(distance <= 0))} values <= 0")
    columns.number(ds.attrs["noise_sigma_mk"], "noise_sigma_mk", str(p), minimum=0.0)
    columns.number(ds.attrs["mean_distance_km"], "mean_distance_km", str(p), minimum=0.0)
    for key in ("x_star_nominal", "y_star_nominal"):
        columns.number(ds.attrs[key], key, str(p), minimum=-1.0, strict=False, maximum=1.0)


@dataclass(frozen=True)
class TransitData:
    """One transit's fit inputs (flagged samples removed)."""

    path: str
    event: str
    planet: str
    x_t: np.ndarray
    y_t: np.ndarray
    dist_corr: np.ndarray  # (<d>/d)^2
    obs_mk: np.ndarray
    sigma_mk: float
    ring: np.ndarray  # 0..n_rings-1
    ring_id: np.ndarray  # global ring numbers, one per local ring
    jac: np.ndarray  # (4, n)
    smear: np.ndarray  # (2, n)
    mean_distance_km: float
    attrs: dict
    #: optional variables (:data:`OPTIONAL_VARS`) the TOD lacks; zeros stand in for them
    absent: frozenset = frozenset()
    #: the good samples' ``time_s`` (s; the correlated-noise likelihood needs it), or None
    time_s: np.ndarray | None = None

    def require(self, option: str) -> None:
        """Check the optional variables a model option needs: present and finite.

        Parameters
        ----------
        option : {"pointing", "smearing"}
            The model option (the ``--pointing`` / ``--smearing`` flag of the commands).

        Raises
        ------
        TODError
            A variable the option needs is missing or holds NaN/inf values; the
            message names the variable and the option.
        """
        rows = {
            **dict(zip(OPTIONAL_VARS["pointing"], self.jac, strict=True)),
            **dict(zip(OPTIONAL_VARS["smearing"], self.smear, strict=True)),
        }
        for name in OPTIONAL_VARS[option]:
            if name in self.absent:
                raise TODError(
                    f"{self.path}: variable {name!r} is missing, and the {option} model "
                    f"(--{option}) needs it"
                )
            n_bad = int(np.sum(~np.isfinite(rows[name])))
            if n_bad:
                raise TODError(
                    f"{self.path}: variable {name!r} has {n_bad} NaN/inf values, and the "
                    f"{option} model (--{option}) needs it"
                )

    @property
    def n(self) -> int:
        """Number of good samples."""
        return self.obs_mk.size

    @property
    def n_rings(self) -> int:
        """Number of rings (pointing periods) with good samples."""
        return self.ring_id.size

    @classmethod
    def from_dataset(cls, ds, path: str = "<memory>") -> TransitData:
        """The fit inputs of a TOD Dataset, checked as :func:`read_tod` checks a file.

        Parameters
        ----------
        ds : xarray.Dataset
            A transit TOD (see the module docstring for its variables).
        path : str
            Where it came from, for error messages and provenance.
        """
        ds = in_canonical_units(ds, path)
        check_tod(ds, path)
        good = ds.flags.values == 0
        if not good.any():
            raise TODError(f"{path}: every sample is flagged (flags != 0): nothing to fit")
        d = ds.distance_km.values[good]
        mean_d = float(ds.attrs["mean_distance_km"])
        ring_id, ring = np.unique(ds.ring.values[good], return_inverse=True)
        zeros = np.zeros(int(good.sum()))

        def var(name):
            return ds[name].values[good] if name in ds else zeros

        return cls(
            path=str(path),
            event=str(ds.attrs.get("event", ds.attrs["planet"])),
            planet=str(ds.attrs["planet"]),
            x_t=ds.x_t.values[good],
            y_t=ds.y_t.values[good],
            dist_corr=(mean_d / d) ** 2,
            obs_mk=ds.total_mk.values[good],
            sigma_mk=float(ds.attrs["noise_sigma_mk"]),
            ring=ring.astype(np.int32),
            ring_id=ring_id,
            jac=np.stack([var(k) for k in ("jac_x_d1", "jac_x_d2", "jac_y_d1", "jac_y_d2")]),
            smear=np.stack([var("smear_x"), var("smear_y")]),
            mean_distance_km=mean_d,
            attrs=dict(ds.attrs),
            absent=frozenset(
                name for names in OPTIONAL_VARS.values() for name in names if name not in ds
            ),
            time_s=ds.time_s.values[good],
        )


def load_transit(source) -> TransitData:
    """A :class:`TransitData` from a TOD file path or an in-memory Dataset."""
    import xarray as xr

    if isinstance(source, xr.Dataset):
        return TransitData.from_dataset(source)
    return TransitData.from_dataset(read_tod(source), str(source))


def load_transits(sources) -> list[TransitData]:
    """:func:`load_transit` of each of ``sources`` (paths or Datasets).

    Raises
    ------
    TODError
        The same data given twice (the same file, or two files with equal data
        checksums): counting one transit twice would shrink every error by sqrt 2.
    """
    import xarray as xr

    out, seen = [], {}
    for s in sources:
        ds = s if isinstance(s, xr.Dataset) else read_tod(s)
        where = "<memory>" if isinstance(s, xr.Dataset) else str(s)
        key = str(ds.attrs.get(CHECKSUM_ATTR) or data_checksum(ds))
        if key in seen:
            raise TODError(
                f"{where}: the same data as {seen[key]} (data checksum {key[:12]}...): a "
                "transit given twice would count twice; give each TOD once"
            )
        seen[key] = where
        out.append(TransitData.from_dataset(ds, where))
    return out
