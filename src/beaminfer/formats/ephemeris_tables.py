"""Ephemeris files: spacecraft state tables and planet observer tables, read (and written).

The readers parse and check; they convert nothing but units (km, km/s, deg, TDB Julian
dates). Frames and centres are returned as stated, for :mod:`beaminfer.geometry.spacecraft`
to turn into beaminfer's barycentric J2000 mean ecliptic (docs/ephemeris.md).

Formats
-------
``horizons``
    A JPL Horizons VECTORS table (``EPHEM_TYPE=VECTORS``, CSV or not): a header with
    ``Center body name``, ``Reference frame`` (``ICRF`` or ``Ecliptic of J2000.0``),
    ``Output units`` (``KM-S``, ``KM-D``, ``AU-D``) and ``Output type`` (geometric states),
    the column line ``JDTDB, Calendar Date (TDB), X, Y, Z[, VX, VY, VZ, ...]`` and the rows
    between ``$$SOE`` and ``$$EOE``.
``horizons-observer``
    A JPL Horizons OBSERVER table (CSV) with the astrometric ``R.A._(ICRF)``,
    ``DEC__(ICRF)`` (sexagesimal or degrees) and the range ``delta`` (au), its time column
    a Julian date (``JDTDB``, ``JDTT``, ``JDUT``) or a calendar date (``Date__(UT)__HR:MN``,
    ``(TT)``, ``(TDB)``); the observer (``Center body name``) is the spacecraft.
``table``
    A plain CSV table: ``#`` comment lines stating ``frame`` (``icrs`` or ``ecliptic``),
    ``centre`` (``ssb``, ``sun``, ``earth``, ``earth-moon-barycenter``) and ``time_scale``
    (``TDB``) as ``# key: value``; then a header line ``jd_tdb, x_km, y_km, z_km`` with
    optionally ``vx_km_s, vy_km_s, vz_km_s``; one row per time.
``netcdf``
    A netCDF file: variables ``jd_tdb`` (time), ``position_km`` (time, 3), optionally
    ``velocity_km_s`` (time, 3); attributes ``frame``, ``centre``, ``time_scale``.

Every reader raises :class:`~beaminfer.errors.EphemerisError` on one line naming the file
and the problem, before anything is computed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.errors import EphemerisError
from beaminfer.formats.files import sha256_file, write_text_atomic

__all__ = [
    "AU_KM",
    "CENTRES",
    "FRAMES",
    "ObserverTable",
    "StateTable",
    "read_observer_table",
    "read_state_table",
    "write_state_csv",
]

#: The astronomical unit (km, IAU 2012).
AU_KM = 149597870.7
#: Frames a state table may be given in: "icrs" (ICRF axes), "ecliptic" (astropy's
#: BarycentricMeanEcliptic of J2000, beaminfer's own), "horizons-ecliptic" (Horizons's
#: "Ecliptic of J2000.0": the ICRF rotated by the IAU 1976 obliquity 84381.448").
FRAMES = ("icrs", "ecliptic", "horizons-ecliptic")
#: Centres a state table may be relative to (astropy's body names; "ssb" the barycentre).
CENTRES = ("ssb", "sun", "earth", "earth-moon-barycenter")
#: Horizons body codes of the centres.
HORIZONS_CENTRE_CODES = {"0": "ssb", "10": "sun", "399": "earth", "3": "earth-moon-barycenter"}


@dataclass(frozen=True)
class StateTable:
    """A spacecraft's tabulated states, as a file gives them.

    Attributes
    ----------
    source : str
        The file.
    sha256 : str
        Its checksum.
    fmt : str
        "horizons", "table" or "netcdf".
    frame : str
        One of :data:`FRAMES`.
    centre : str
        One of :data:`CENTRES`.
    jd_tdb : numpy.ndarray, shape (n,)
        Strictly increasing TDB Julian dates.
    pos_km : numpy.ndarray, shape (n, 3)
        Positions relative to ``centre`` in ``frame``, km.
    vel_km_s : numpy.ndarray or None, shape (n, 3)
        Velocities, km/s, when the file has them.
    target : str
        The body the file says it tabulates ("" when it does not say).
    """

    source: str
    sha256: str
    fmt: str
    frame: str
    centre: str
    jd_tdb: np.ndarray
    pos_km: np.ndarray
    vel_km_s: np.ndarray | None
    target: str = ""


@dataclass(frozen=True)
class ObserverTable:
    """A planet's astrometric direction and range seen from the spacecraft (Horizons OBSERVER).

    Attributes
    ----------
    source, sha256 : str
        The file and its checksum.
    target : str
        The planet (lower case, as the header's ``Target body name`` gives it).
    jd_tdb : numpy.ndarray, shape (n,)
        Strictly increasing TDB Julian dates.
    ra_deg, dec_deg : numpy.ndarray, shape (n,)
        Astrometric right ascension and declination (ICRF), deg.
    distance_km : numpy.ndarray, shape (n,)
        Range (light-time corrected), km.
    """

    source: str
    sha256: str
    target: str
    jd_tdb: np.ndarray
    ra_deg: np.ndarray
    dec_deg: np.ndarray
    distance_km: np.ndarray


def _text(path) -> tuple[Path, str]:
    p = Path(path)
    if not p.is_file():
        raise EphemerisError(f"ephemeris file not found: {p}")
    try:
        return p, p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise EphemerisError(f"{p}: cannot read ({exc.strerror})") from None


def _check_times(jd: np.ndarray, where: str) -> None:
    if jd.size < 4:
        raise EphemerisError(f"{where}: {jd.size} rows; interpolation needs at least 4")
    if not np.all(np.isfinite(jd)):
        raise EphemerisError(f"{where}: a time is not a number")
    bad = np.flatnonzero(np.diff(jd) <= 0)
    if bad.size:
        raise EphemerisError(
            f"{where}: times are not increasing (row {bad[0] + 2}: JD {jd[bad[0] + 1]:.6f} "
            f"after {jd[bad[0]]:.6f})"
        )


def _check_finite(a: np.ndarray, what: str, where: str) -> None:
    if not np.all(np.isfinite(a)):
        row = int(np.flatnonzero(~np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1))[0])
        raise EphemerisError(f"{where}: {what} is not a number in row {row + 1}")


# --- JPL Horizons ---------------------------------------------------------------------


def _horizons_blocks(text: str, where: str) -> tuple[list[str], list[str]]:
    """The header lines and the data lines between $$SOE and $$EOE."""
    lines = text.splitlines()
    try:
        soe = next(i for i, s in enumerate(lines) if s.strip() == "$$SOE")
        eoe = next(i for i, s in enumerate(lines) if s.strip() == "$$EOE")
    except StopIteration:
        raise EphemerisError(
            f"{where}: no $$SOE ... $$EOE block: not a JPL Horizons table"
        ) from None
    if eoe < soe:
        raise EphemerisError(f"{where}: $$EOE before $$SOE")
    rows = [s for s in lines[soe + 1 : eoe] if s.strip()]
    if not rows:
        raise EphemerisError(f"{where}: the $$SOE ... $$EOE block is empty")
    return lines[:soe], rows


def _header_value(header: list[str], key: str) -> str | None:
    pattern = re.compile(rf"^\s*{key}\s*:\s*(.*)$", re.IGNORECASE)
    for line in header:
        m = pattern.match(line)
        if m:
            return m.group(1).strip()
    return None


def _body_code(value: str | None) -> str | None:
    """The Horizons code in "Name (code) {source: ...}"."""
    if value is None:
        return None
    m = re.search(r"\((-?\d+)\)", value.split("{")[0])
    return m.group(1) if m else None


def _column_line(header: list[str], first: str) -> list[str]:
    """The column names: the last header line that starts with ``first``."""
    for line in reversed(header):
        names = [c.strip() for c in line.split(",")]
        if names and names[0].upper().startswith(first):
            return names
    return []


def _horizons_centre(header: list[str], where: str) -> str:
    value = _header_value(header, "Center body name")
    code = _body_code(value)
    if code not in HORIZONS_CENTRE_CODES:
        raise EphemerisError(
            f"{where}: centre {value!r} is not one beaminfer reads (Horizons codes "
            f"{', '.join(f'500@{c}' for c in HORIZONS_CENTRE_CODES)})"
        )
    site = _header_value(header, "Center-site name")
    if site is not None and site.upper() not in ("BODY CENTER", "BODY CENTRE"):
        raise EphemerisError(f"{where}: centre site {site!r}: give a body-centre table (500@...)")
    return HORIZONS_CENTRE_CODES[code]


def _horizons_frame(header: list[str], where: str) -> str:
    value = _header_value(header, "Reference frame")
    plane = _header_value(header, "Reference plane") or _header_value(header, "Coordinate systm")
    text = " ".join(v for v in (value, plane) if v)
    if not text:
        raise EphemerisError(f"{where}: no 'Reference frame' line: the axes are unknown")
    up = text.upper()
    if "B1950" in up or "FK4" in up or "OF DATE" in up:
        raise EphemerisError(
            f"{where}: reference frame {text!r} is not ICRF or the Ecliptic of J2000.0"
        )
    if "ECLIPTIC" in up:
        return "horizons-ecliptic"
    if "ICRF" in up or "J2000" in up:
        return "icrs"
    raise EphemerisError(
        f"{where}: reference frame {text!r} is not ICRF or the Ecliptic of J2000.0"
    )


def _horizons_units(header: list[str], where: str) -> tuple[float, float]:
    """(km per length unit, seconds per time unit) of ``Output units``."""
    value = (_header_value(header, "Output units") or "KM-S").upper().replace(" ", "")
    table = {"KM-S": (1.0, 1.0), "KM-D": (1.0, 86400.0), "AU-D": (AU_KM, 86400.0)}
    if value not in table:
        raise EphemerisError(f"{where}: output units {value!r} not one of {', '.join(table)}")
    return table[value]


def _target(header: list[str]) -> str:
    value = _header_value(header, "Target body name") or ""
    return value.split("(")[0].split("{")[0].strip()


def _read_horizons_vectors(p: Path, text: str) -> StateTable:
    where = str(p)
    header, rows = _horizons_blocks(text, where)
    if not any("JDTDB" in line.upper() for line in header):
        scale = "UT" if any("JDUT" in line.upper() for line in header) else "not TDB"
        raise EphemerisError(
            f"{where}: time scale {scale}: a VECTORS table must be in TDB (column JDTDB)"
        )
    kind = (_header_value(header, "Output type") or "GEOMETRIC").upper()
    if "GEOMETRIC" not in kind:
        raise EphemerisError(
            f"{where}: output type {kind!r}: beaminfer needs geometric states (VEC_CORR=NONE)"
        )
    frame = _horizons_frame(header, where)
    centre = _horizons_centre(header, where)
    km, per_s = _horizons_units(header, where)
    csv = "," in rows[0]
    if not csv:
        raise EphemerisError(f"{where}: not a CSV table: request CSV_FORMAT=YES from Horizons")
    names = [c.strip().upper() for c in _column_line(header, "JDTDB")]
    if not {"X", "Y", "Z"} <= set(names):
        raise EphemerisError(f"{where}: no column line 'JDTDB, ..., X, Y, Z' before $$SOE")
    col = {n: i for i, n in enumerate(names)}
    has_v = {"VX", "VY", "VZ"} <= set(names)
    need = max(col[k] for k in (("X", "Y", "Z", "VX", "VY", "VZ") if has_v else ("X", "Y", "Z")))
    values = []
    for i, line in enumerate(rows):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) <= need:
            raise EphemerisError(f"{where}: data row {i + 1} has {len(cells)} columns")
        try:
            keys = ("JDTDB", "X", "Y", "Z", *(("VX", "VY", "VZ") if has_v else ()))
            values.append([float(cells[col[k]]) for k in keys])
        except ValueError:
            raise EphemerisError(f"{where}: data row {i + 1} holds a non-number") from None
    a = np.asarray(values, dtype=float)
    jd = a[:, 0]
    _check_times(jd, where)
    pos = a[:, 1:4] * km
    vel = a[:, 4:7] * km / per_s if has_v else None
    _check_finite(pos, "a position", where)
    return StateTable(
        where, sha256_file(p), "horizons", frame, centre, jd, pos, vel, _target(header)
    )


# --- plain tables ---------------------------------------------------------------------


def _stated(value, what: str, allowed, where: str) -> str:
    name = str(value or "").strip().lower()
    if name == "":
        raise EphemerisError(f"{where}: the {what} is not stated (one of {', '.join(allowed)})")
    if what == "centre" and name in ("barycentric", "solar-system-barycenter", "0"):
        name = "ssb"
    if name not in allowed:
        raise EphemerisError(f"{where}: {what} {value!r} is not one of {', '.join(allowed)}")
    return name


def _check_scale(value, where: str) -> None:
    if str(value or "").strip().upper() != "TDB":
        raise EphemerisError(
            f"{where}: time scale {value!r}: the table's times must be TDB Julian dates "
            "(state '# time_scale: TDB')"
        )


def _read_csv_table(p: Path, text: str) -> StateTable:
    where = str(p)
    meta, header, rows = {}, None, []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = re.match(r"#\s*([A-Za-z_]+)\s*[:=]\s*(.*)$", s)
            if m:
                meta[m.group(1).lower()] = m.group(2).strip()
            continue
        if header is None:
            header = [c.strip().lower() for c in s.split(",")]
            continue
        try:
            rows.append([float(c) for c in s.split(",")])
        except ValueError:
            raise EphemerisError(f"{where}: line {n} holds a non-number") from None
    frame = _stated(meta.get("frame"), "frame", FRAMES, where)
    centre = _stated(meta.get("centre", meta.get("center")), "centre", CENTRES, where)
    _check_scale(meta.get("time_scale"), where)
    if header is None or not {"jd_tdb", "x_km", "y_km", "z_km"} <= set(header):
        raise EphemerisError(f"{where}: the header line must name jd_tdb, x_km, y_km, z_km")
    if any(len(r) != len(header) for r in rows):
        raise EphemerisError(f"{where}: a row has not {len(header)} columns")
    a = np.asarray(rows, dtype=float).reshape(-1, len(header))
    col = {n: i for i, n in enumerate(header)}
    jd = a[:, col["jd_tdb"]]
    _check_times(jd, where)
    pos = a[:, [col["x_km"], col["y_km"], col["z_km"]]]
    vel = None
    if {"vx_km_s", "vy_km_s", "vz_km_s"} <= set(header):
        vel = a[:, [col["vx_km_s"], col["vy_km_s"], col["vz_km_s"]]]
    _check_finite(pos, "a position", where)
    return StateTable(where, sha256_file(p), "table", frame, centre, jd, pos, vel, "")


def _read_netcdf_table(p: Path) -> StateTable:
    import xarray as xr

    where = str(p)
    try:
        ds = xr.load_dataset(p, engine="h5netcdf")
    except Exception as exc:  # h5py/netCDF raise many types for a bad file
        raise EphemerisError(f"{p}: not a readable netCDF file ({type(exc).__name__})") from None
    a = ds.attrs
    frame = _stated(a.get("frame"), "frame", FRAMES, where)
    centre = _stated(a.get("centre", a.get("center")), "centre", CENTRES, where)
    _check_scale(a.get("time_scale"), where)
    for v in ("jd_tdb", "position_km"):
        if v not in ds:
            raise EphemerisError(f"{where}: missing variable {v!r}")
    jd = np.asarray(ds["jd_tdb"].values, dtype=float)
    _check_times(jd, where)
    pos = np.asarray(ds["position_km"].values, dtype=float)
    if pos.shape != (jd.size, 3):
        raise EphemerisError(f"{where}: 'position_km' must be (time, 3), got {pos.shape}")
    vel = None
    if "velocity_km_s" in ds:
        vel = np.asarray(ds["velocity_km_s"].values, dtype=float)
        if vel.shape != pos.shape:
            raise EphemerisError(f"{where}: 'velocity_km_s' must be (time, 3)")
    _check_finite(pos, "a position", where)
    return StateTable(where, sha256_file(p), "netcdf", frame, centre, jd, pos, vel, "")


def read_state_table(path) -> StateTable:
    """Read a spacecraft state table: Horizons VECTORS, plain CSV or netCDF (module docstring).

    The format is told by the content: a ``$$SOE`` line makes a Horizons table, an HDF5
    signature a netCDF file, anything else a plain CSV table.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    StateTable

    Raises
    ------
    EphemerisError
        One line: missing file, unknown frame, centre, units or time scale, too few or
        non-increasing times, non-numbers.
    """
    p = Path(path)
    if not p.is_file():
        raise EphemerisError(f"ephemeris file not found: {p}")
    with p.open("rb") as fh:
        magic = fh.read(8)
    if magic.startswith(b"\x89HDF") or magic.startswith(b"CDF"):
        return _read_netcdf_table(p)
    p, text = _text(p)
    if "$$SOE" in text:
        return _read_horizons_vectors(p, text)
    return _read_csv_table(p, text)


# --- Horizons OBSERVER ----------------------------------------------------------------

_TIME_COLUMNS = {"JDTDB": "tdb", "JDTT": "tt", "JDUT": "utc"}


def _sexagesimal(cell: str, hours: bool) -> float:
    parts = cell.split()
    if len(parts) == 1:
        return float(parts[0])
    sign = -1.0 if parts[0].startswith("-") else 1.0
    d, m, s = abs(float(parts[0])), float(parts[1]), float(parts[2])
    value = sign * (d + m / 60.0 + s / 3600.0)
    return value * 15.0 if hours else value


def read_observer_table(path) -> ObserverTable:
    """Read a JPL Horizons OBSERVER table of a planet seen from the spacecraft (CSV).

    Parameters
    ----------
    path : path-like
        The file (module docstring: ``horizons-observer``).

    Returns
    -------
    ObserverTable
        Times converted to TDB (from UT or TT with astropy).

    Raises
    ------
    EphemerisError
        One line: not a Horizons table, no astrometric RA/Dec (ICRF) or range column, an
        unknown time column, non-increasing times.
    """
    p, text = _text(path)
    where = str(p)
    header, rows = _horizons_blocks(text, where)
    names = []
    for line in reversed(header):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) > 2 and cells[0].upper().startswith(("DATE", "JD")):
            names = cells
            break
    if not names:
        raise EphemerisError(f"{where}: no column line (Date..., R.A._(ICRF), ...) before $$SOE")
    up = [n.upper() for n in names]
    ra_i = next((i for i, n in enumerate(up) if n.startswith("R.A.") and "ICRF" in n), None)
    dec_i = next((i for i, n in enumerate(up) if n.startswith("DEC") and "ICRF" in n), None)
    d_i = next((i for i, n in enumerate(up) if n == "DELTA"), None)
    if ra_i is None or dec_i is None:
        raise EphemerisError(
            f"{where}: no astrometric R.A._(ICRF) / DEC__(ICRF) columns (Horizons quantity 1)"
        )
    if d_i is None:
        raise EphemerisError(f"{where}: no range column 'delta' (Horizons quantity 20)")
    first = up[0].replace("_", "")
    scale = next((s for k, s in _TIME_COLUMNS.items() if first.endswith(k)), None)
    calendar = scale is None
    if calendar:
        m = re.search(r"\((UT|UTC|TT|TDB)\)", up[0])
        if not m:
            raise EphemerisError(f"{where}: time column {names[0]!r} names no time scale")
        scale = {"UT": "utc", "UTC": "utc", "TT": "tt", "TDB": "tdb"}[m.group(1)]
    times, ra, dec, dist = [], [], [], []
    for i, line in enumerate(rows):
        cells = [c.strip() for c in line.split(",")]
        if len(cells) <= max(ra_i, dec_i, d_i):
            raise EphemerisError(f"{where}: data row {i + 1} has {len(cells)} columns")
        try:
            times.append(cells[0] if calendar else float(cells[0]))
            ra.append(_sexagesimal(cells[ra_i], hours=len(cells[ra_i].split()) == 3))
            dec.append(_sexagesimal(cells[dec_i], hours=False))
            dist.append(float(cells[d_i]) * AU_KM)
        except ValueError:
            raise EphemerisError(f"{where}: data row {i + 1} holds a non-number") from None
    jd = _to_jd_tdb(times, scale, calendar, where)
    _check_times(jd, where)
    return ObserverTable(
        where,
        sha256_file(p),
        _target(header).lower(),
        jd,
        np.asarray(ra),
        np.asarray(dec),
        np.asarray(dist),
    )


def _to_jd_tdb(times, scale: str, calendar: bool, where: str) -> np.ndarray:
    from astropy.time import Time

    if not calendar and scale == "tdb":
        return np.asarray(times, dtype=float)
    try:
        if calendar:
            iso = [_horizons_date(s) for s in times]
            t = Time(iso, scale=scale)
        else:
            t = Time(np.asarray(times, dtype=float), format="jd", scale=scale)
    except ValueError as exc:
        raise EphemerisError(f"{where}: a date is not readable ({exc})") from None
    tdb = t.tdb
    return tdb.jd1 + tdb.jd2


_MONTHS = {m: i for i, m in enumerate("JAN FEB MAR APR MAY JUN JUL AUG SEP OCT NOV DEC".split(), 1)}


def _horizons_date(cell: str) -> str:
    """'2026-Jan-21 17:00[:00.000]' (optionally 'A.D. ' first) -> ISO."""
    s = cell.replace("A.D.", "").strip()
    m = re.match(r"(\d{4})-([A-Za-z]{3})-(\d{2})\s+(\d{2}):(\d{2})(?::(\d{2}(?:\.\d*)?))?", s)
    if not m:
        raise ValueError(f"date {cell!r}")
    year, mon, day, hh, mm, ss = m.groups()
    return f"{year}-{_MONTHS[mon.upper()]:02d}-{day}T{hh}:{mm}:{ss or '00'}"


def write_state_csv(path, jd_tdb, pos_km, vel_km_s=None, *, frame: str, centre: str, header=()):
    """Write a plain state table (format ``table``) atomically.

    Parameters
    ----------
    path : path-like
        The CSV file.
    jd_tdb : array_like, shape (n,)
        TDB Julian dates.
    pos_km : array_like, shape (n, 3)
        Positions, km.
    vel_km_s : array_like, shape (n, 3), optional
        Velocities, km/s.
    frame, centre : str
        As :data:`FRAMES`, :data:`CENTRES`.
    header : iterable of str
        More ``# key: value`` lines (provenance).
    """
    cols = ["jd_tdb", "x_km", "y_km", "z_km"]
    data = [np.asarray(jd_tdb, float)[:, None], np.asarray(pos_km, float)]
    if vel_km_s is not None:
        cols += ["vx_km_s", "vy_km_s", "vz_km_s"]
        data.append(np.asarray(vel_km_s, float))
    a = np.hstack(data)
    lines = [f"# frame: {frame}", f"# centre: {centre}", "# time_scale: TDB", *header]
    lines.append(", ".join(cols))
    lines += [", ".join(f"{v:.17g}" for v in row) for row in a]
    return write_text_atomic(path, "\n".join(lines) + "\n")
