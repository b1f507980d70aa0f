"""Many-file timelines for ``beaminfer import``: ordered, checked, streamed, cut.

A mission's TOD comes as many files (litebird_sim writes one per observation, Planck one
per operational day). :func:`import_timeline` reads their time spans first (times only),
puts the files in time order and refuses a gap between two files longer than
``max_gap_s`` (a missing stretch: the planet may have crossed the beam in it) and an
overlap whose samples differ; an overlap whose samples are the same (a repeated boundary
sample, a file given twice) is reconciled by dropping the repeats. It then reads the files
one at a time, keeps only the samples that pass the :class:`~beaminfer.ingest.convert.Cut`
(the patch, and a radius of a few FWHM around the beam centre) and drops the rest before
the next file is read, so the memory is one file plus the kept samples. The planet's table
and the spacecraft's orbit are built once, over the whole timeline, so a transit split
across files gives the same TOD, bit for bit, as the same samples in one file
(tests/ingest/test_import_timeline.py).

Every output TOD records the files and their checksums, one a line in time order
(``import_source``, ``import_source_sha256``, ``import_n_files``), and the cut
(``import_cut*``, ``import_samples_read``).
"""

from __future__ import annotations

import gc
import glob
from dataclasses import dataclass, replace
from pathlib import Path

import h5py
import numpy as np

from beaminfer.constants import SECONDS_PER_DAY
from beaminfer.errors import BeamInferError
from beaminfer.formats.ephemeris_tables import read_state_table
from beaminfer.formats.files import atomic_group, refuse_existing, sha256_file
from beaminfer.formats.tod import write_tod
from beaminfer.geometry.ephemeris import tabulate_body
from beaminfer.ingest.convert import (
    CHUNK_S,
    PATCH_HALF_WIDTH_DEG,
    RADIUS_FWHM,
    TRANSIT_GAP_DAYS,
    Cut,
    Kept,
    check_gap_days,
    cut_samples,
    kept_datasets,
    no_transit_error,
    take,
)
from beaminfer.ingest.external import ExternalTOD
from beaminfer.ingest.geometry import spacecraft, spacecraft_source
from beaminfer.ingest.litebird import _epoch
from beaminfer.ingest.read import read_external
from beaminfer.ingest.timescale import to_jd_tdb

__all__ = [
    "CUT_BLOCK",
    "OVERLAP_TOLERANCE_S",
    "TimelineFile",
    "expand_inputs",
    "file_span",
    "import_timeline",
    "order_files",
]

#: Two samples of overlapping files are the same sample when their times agree this well (s).
OVERLAP_TOLERANCE_S = 1e-6
#: A file is cut in blocks of this many samples (the cut's temporaries, ~0.3 kB a sample,
#: stay ~150 MB); the kept samples do not depend on it (the directions of the candidates
#: are computed exactly).
CUT_BLOCK = 500_000
#: The files' buffers are collected (``gc.collect``: the readers' xarray objects hold
#: cycles) once this many samples were read since the last collection, so that a long
#: timeline holds about one file at a time; a full collection costs ~0.2 s in a process
#: that has JAX loaded, which dominated the import of many small files.
COLLECT_EVERY_SAMPLES = 1_000_000


@dataclass(frozen=True)
class TimelineFile:
    """One input file's place in the timeline.

    Attributes
    ----------
    path : str
        The file.
    sha256 : str
        Its checksum.
    jd_first_tdb, jd_last_tdb : float
        TDB Julian dates of its first and last sample.
    n_samples : int
        Its samples.
    sample_rate_hz : float
        Its sampling rate.
    """

    path: str
    sha256: str
    jd_first_tdb: float
    jd_last_tdb: float
    n_samples: int
    sample_rate_hz: float


def expand_inputs(items) -> list[Path]:
    """The files named by ``items``: paths, or glob patterns (``day_*.nc``) expanded, sorted.

    Raises
    ------
    BeamInferError
        A name that is neither a file nor a pattern matching one; a file named twice.
    """
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_file():
            out.append(p)
            continue
        if any(c in str(item) for c in "*?["):
            hits = sorted(Path(h) for h in glob.glob(str(item)) if Path(h).is_file())
            if not hits:
                raise BeamInferError(f"no input file matches {item!r}")
            out.extend(hits)
            continue
        raise BeamInferError(f"input file not found: {item}")
    seen = set()
    for p in out:
        key = p.resolve()
        if key in seen:
            raise BeamInferError(f"{p}: named twice in the inputs")
        seen.add(key)
    return out


def _generic_span(path: Path):
    import xarray as xr

    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            a = dict(ds.attrs)
            t = np.asarray(ds["time"].values, dtype=float) if "time" in ds else None
    except Exception as exc:  # h5py/netCDF raise many types for a bad file
        raise BeamInferError(f"{path}: not a readable netCDF file ({type(exc).__name__})") from None
    where = str(path)
    for key in ("time_epoch", "time_scale"):
        if key not in a:
            raise BeamInferError(f"{where}: missing attribute {key!r}")
    if t is None or t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise BeamInferError(f"{where}: variable 'time' must be finite and increasing")
    rate = float(a.get("sample_rate_hz", 0.0)) or (
        1.0 / float(np.median(np.diff(t))) if t.size > 1 else 1.0
    )
    jd, _ = to_jd_tdb(a["time_epoch"], a["time_scale"], t[[0, -1]], where)
    return jd, t.size, rate


def _litebird_span(path: Path):
    where = str(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise BeamInferError(f"{path}: not a readable HDF5 file ({exc})") from None
    with f:
        if "tod" not in f:
            raise BeamInferError(f"{path}: no dataset 'tod' (not a litebird_sim observation file)")
        tod = f["tod"]
        n = int(tod.shape[1])
        rate = float(tod.attrs["sampling_rate_hz"])
        epoch = _epoch(tod.attrs, where)
    jd, _ = to_jd_tdb(epoch, "UTC", np.array([0.0, (n - 1) / rate]), where)
    return jd, n, rate


def file_span(fmt: str, path) -> TimelineFile:
    """A file's time span and checksum, from its times alone (no pointing, no signal).

    Parameters
    ----------
    fmt : str
        "generic" or "litebird" (:data:`beaminfer.ingest.read.FORMATS`).
    path : path-like
        The file.
    """
    p = Path(path)
    if not p.is_file():
        raise BeamInferError(f"input file not found: {p}")
    if fmt == "generic":
        jd, n, rate = _generic_span(p)
    elif fmt == "litebird":
        jd, n, rate = _litebird_span(p)
    else:
        raise BeamInferError(f"unknown input format {fmt!r}")
    return TimelineFile(str(p), sha256_file(p), float(jd[0]), float(jd[-1]), n, rate)


def order_files(files, *, max_gap_s: float = 0.0) -> list[TimelineFile]:
    """The files in time order, checked for gaps (overlaps are checked sample by sample).

    Parameters
    ----------
    files : iterable of TimelineFile
        The spans (:func:`file_span`).
    max_gap_s : float
        The longest stretch without samples accepted between two files; a file's next
        sample is due 1/rate after its last, and up to half a sample more is no gap.

    Raises
    ------
    BeamInferError
        A gap longer than ``max_gap_s`` (one line naming both files and the gap), or a
        file inside another's span.
    """
    out = sorted(files, key=lambda f: (f.jd_first_tdb, f.jd_last_tdb))
    for a, b in zip(out, out[1:], strict=False):
        step_s = 1.0 / a.sample_rate_hz
        gap_s = (b.jd_first_tdb - a.jd_last_tdb) * SECONDS_PER_DAY - step_s
        if gap_s > 0.5 * step_s and gap_s > max_gap_s:
            raise BeamInferError(
                f"{Path(b.path).name}: a gap of {gap_s:.6g} s after {Path(a.path).name} "
                f"(no sample from JD {a.jd_last_tdb:.6f} to {b.jd_first_tdb:.6f} TDB); "
                "give the missing file, or --max-gap-s to accept the gap"
            )
        if b.jd_last_tdb <= a.jd_last_tdb:
            raise BeamInferError(
                f"{Path(b.path).name}: lies inside {Path(a.path).name}'s time span: the "
                "two files overlap entirely"
            )
    return out


def _rebase(ext: ExternalTOD, first: ExternalTOD) -> ExternalTOD:
    """``ext`` with its times counted from ``first``'s epoch (its own when they agree)."""
    if ext.jd_epoch_tdb == first.jd_epoch_tdb and ext.time_epoch == first.time_epoch:
        return ext
    from astropy.time import Time

    def epoch(e):
        scale = e.time_scale.lower()
        if isinstance(e.time_epoch, str):
            return Time(e.time_epoch, scale=scale)
        return Time(float(e.time_epoch), format="mjd", scale=scale)

    offset_s = float((epoch(ext).tdb - epoch(first).tdb).sec)
    t = ext.time_s + offset_s
    jd, _ = to_jd_tdb(first.time_epoch, first.time_scale, t, ext.source)
    return replace(ext, time_s=t, jd_tdb=jd, jd_epoch_tdb=first.jd_epoch_tdb)


def _drop_repeats(ext: ExternalTOD, tail: ExternalTOD | None, prev_name: str) -> ExternalTOD:
    """``ext`` without the samples that repeat ``tail`` (the previous file's last ones).

    Raises BeamInferError when the overlapping samples are not the same samples.
    """
    if tail is None or tail.n == 0:
        return ext
    tol_d = OVERLAP_TOLERANCE_S / SECONDS_PER_DAY
    n_over = int(np.searchsorted(ext.jd_tdb, tail.jd_tdb[-1] + tol_d, side="right"))
    if n_over == 0:
        return ext
    j = np.searchsorted(tail.jd_tdb, ext.jd_tdb[0] - tol_d)
    mine = slice(0, n_over)
    theirs = slice(j, j + n_over)
    same = (
        tail.n - j == n_over
        and np.all(np.abs(tail.jd_tdb[theirs] - ext.jd_tdb[mine]) <= tol_d)
        and np.array_equal(tail.signal_mk[theirs], ext.signal_mk[mine])
        and np.allclose(tail.quat[theirs], ext.quat[mine], rtol=0.0, atol=1e-12)
    )
    if not same:
        raise BeamInferError(
            f"{Path(ext.source).name}: its first {n_over} samples overlap "
            f"{Path(prev_name).name}'s last ones and differ from them (times, signal or "
            "pointing): cannot tell which to keep"
        )
    return take(ext, slice(n_over, None)) if ext.sc_pos_km is None else _take_with_sc(ext, n_over)


def _take_with_sc(ext: ExternalTOD, n_over: int) -> ExternalTOD:
    """``ext`` from sample ``n_over`` on, its spacecraft positions kept."""
    out = take(ext, slice(n_over, None))
    sc_jd = ext.sc_jd_tdb if ext.sc_jd_tdb is not None else ext.jd_tdb
    return replace(out, sc_pos_km=ext.sc_pos_km, sc_jd_tdb=sc_jd)


def _with_previous_position(ext: ExternalTOD, last) -> ExternalTOD:
    """Prepend the previous file's last spacecraft position (the same velocity at the seam)."""
    if ext.sc_pos_km is None or last is None:
        return ext
    jd = ext.sc_jd_tdb if ext.sc_jd_tdb is not None else ext.jd_tdb
    if last[0] >= jd[0]:
        return ext
    return replace(
        ext,
        sc_pos_km=np.concatenate([last[1][None, :], ext.sc_pos_km]),
        sc_jd_tdb=np.concatenate([[last[0]], jd]),
    )


def _concat(pieces: list[Kept], first: ExternalTOD) -> Kept:
    def cat(name):
        parts = [getattr(k.ext, name) for k in pieces]
        return None if any(p is None for p in parts) else np.concatenate(parts)

    ext = replace(
        first,
        jd_tdb=cat("jd_tdb"),
        time_s=cat("time_s"),
        quat=np.concatenate([k.ext.quat for k in pieces]),
        signal_mk=cat("signal_mk"),
        flags=cat("flags"),
        ring=cat("ring"),
        spin_axis=cat("spin_axis"),
        sc_pos_km=None,
        sc_jd_tdb=None,
    )
    return Kept(
        ext,
        np.concatenate([k.g for k in pieces]),
        np.concatenate([k.distance_km for k in pieces]),
        np.concatenate([k.x for k in pieces]),
        np.concatenate([k.y for k in pieces]),
        sum(k.n_read for k in pieces),
    )


def _check_same_detector(ext: ExternalTOD, first: ExternalTOD) -> None:
    if ext.detector != first.detector:
        raise BeamInferError(f"{ext.source}: detector {ext.detector!r}, not {first.detector!r}")
    if abs(ext.noise_sigma_mk / first.noise_sigma_mk - 1.0) > 1e-9:
        raise BeamInferError(
            f"{ext.source}: white-noise rms {ext.noise_sigma_mk:.6g} mK differs from "
            f"{Path(first.source).name}'s {first.noise_sigma_mk:.6g} mK: import them apart"
        )
    if ext.beam_centre != first.beam_centre:
        raise BeamInferError(f"{ext.source}: a beam centre other than {first.source}'s")


def import_timeline(
    fmt: str,
    inputs,
    detector: str,
    planet: str,
    out_dir,
    *,
    cut: Cut | None = None,
    half_width_deg: float = PATCH_HALF_WIDTH_DEG,
    radius_fwhm: float | None = None,
    fwhm_arcmin: float = 0.0,
    radius_deg: float | None = None,
    chunk_s: float = CHUNK_S,
    gap_days: float = TRANSIT_GAP_DAYS,
    ephemeris: str = "builtin",
    spacecraft_ephemeris=None,
    max_gap_s: float = 0.0,
    force: bool = False,
    check=None,
) -> list[Path]:
    """Import one detector's transits from a timeline of files (module docstring).

    Parameters
    ----------
    fmt : str
        "generic" or "litebird".
    inputs : iterable of path-like or str
        The files, or glob patterns (:func:`expand_inputs`), in any order.
    detector, planet : str
        The detector and the planet.
    out_dir : path-like
        The output folder; one TOD per transit, ``<planet>_<n>_<detector>.nc``.
    cut : Cut, optional
        The samples kept; default: the paper's patch and, when a FWHM is known (the
        files' own, or ``fwhm_arcmin``), ``radius_fwhm`` (default
        :data:`~beaminfer.ingest.convert.RADIUS_FWHM`) times it.
    half_width_deg, radius_fwhm, fwhm_arcmin : float
        See ``cut``: the patch's half-width (deg), the radius in FWHM, the FWHM.
    radius_deg : float, optional
        The radius in degrees instead (0: the patch alone); ignored when ``cut`` is given.
    chunk_s, gap_days : float
        As :func:`beaminfer.ingest.convert.transit_datasets`.
    ephemeris : str
        The planetary ephemeris ("builtin", a DE name, a kernel path).
    spacecraft_ephemeris : path-like, optional
        A spacecraft state table (Horizons VECTORS, CSV, netCDF), used for the files that
        carry no spacecraft positions.
    max_gap_s : float
        The longest gap between two files accepted (:func:`order_files`).
    force : bool
        Overwrite existing outputs.
    check : callable, optional
        Called between files and before the outputs are put in place (an interrupt
        latch's ``check``).

    Returns
    -------
    list of Path

    Raises
    ------
    BeamInferError
        A gap, an unreconcilable overlap, a file of another detector or noise level, no
        transit; nothing is written then.
    """
    if not chunk_s > 0:
        raise BeamInferError("--chunk-s must be > 0")
    check_gap_days(gap_days, None)
    if cut is None and radius_deg is not None:
        cut = Cut.make(half_width_deg, radius_deg=radius_deg)
    if cut is None:  # the options checked before any file is read; the FWHM comes later
        Cut.make(half_width_deg, radius_fwhm=RADIUS_FWHM if radius_fwhm is None else radius_fwhm)
    paths = expand_inputs(inputs)
    if not paths:
        raise BeamInferError("no input file")
    files = order_files([file_span(fmt, p) for p in paths], max_gap_s=max_gap_s)
    table = read_state_table(spacecraft_ephemeris) if spacecraft_ephemeris else None
    first = body = orbit = tail = last_sc = None
    pieces, sources = [], []
    uncollected = 0
    for k, f in enumerate(files):
        if check is not None:
            check()
        ext = read_external(fmt, f.path, detector)
        if first is None:
            first = ext
            check_gap_days(gap_days, ext.sample_rate_hz)  # before the files are cut
            jd0, jd1 = ext.jd_epoch_tdb, files[-1].jd_last_tdb
            body = tabulate_body(planet, jd0, jd1, ephemeris)
            if cut is None:
                fwhm = fwhm_arcmin or ext.fwhm_arcmin
                opts = {"radius_fwhm": radius_fwhm} if radius_fwhm is not None else {}
                cut = Cut.make(half_width_deg, fwhm_arcmin=fwhm, **opts)
        else:
            _check_same_detector(ext, first)
            ext = _drop_repeats(_rebase(ext, first), tail, files[k - 1].path)
        sources.append(spacecraft_source(ext, table)["import_spacecraft"])
        if ext.sc_pos_km is not None:
            ext = _with_previous_position(ext, last_sc)
            sc_jd = ext.sc_jd_tdb if ext.sc_jd_tdb is not None else ext.jd_tdb
            last_sc = (float(sc_jd[-1]), ext.sc_pos_km[-1].copy())
            here = spacecraft(ext, ephemeris)
        else:
            if orbit is None:
                orbit = spacecraft(first, ephemeris, table, span=(jd0, jd1))
                if table is not None:
                    orbit.require_span(files[0].jd_first_tdb, jd1, "the timeline")
            here = orbit
        for lo in range(0, ext.n, CUT_BLOCK):
            block = take(ext, slice(lo, lo + CUT_BLOCK)) if ext.n > CUT_BLOCK else ext
            pieces.append(
                cut_samples(block, planet, cut, ephemeris=ephemeris, body=body, orbit=here)
            )
            del block
        nxt = files[k + 1].jd_first_tdb if k + 1 < len(files) else np.inf
        tol_d = OVERLAP_TOLERANCE_S / SECONDS_PER_DAY
        tail = take(ext, ext.jd_tdb >= nxt - tol_d) if ext.n else None
        if k == 0 and first.n > 2:
            # keep the first file's metadata and end times, not its samples (memory), and
            # no positions: the orbit of later files without positions is not the file's
            first = take(first, np.array([0, first.n - 1]))
        uncollected += ext.n
        del ext
        if uncollected >= COLLECT_EVERY_SAMPLES:
            gc.collect()
            uncollected = 0
    kept = _concat(pieces, first)
    if kept.ext.n == 0:
        days = files[-1].jd_last_tdb - files[0].jd_first_tdb
        source = files[0].path if len(files) == 1 else f"{len(files)} files"
        raise no_transit_error(source, planet, detector, cut, days)
    names = [Path(f.path).name for f in files]
    extra = {
        "import_source": "\n".join(names),
        "import_source_sha256": "\n".join(f.sha256 for f in files),
        "import_n_files": len(files),
        "import_max_gap_s": float(max_gap_s),
        "import_spacecraft": "\n".join(dict.fromkeys(sources)),
    }
    sc = spacecraft_source(first, table)
    if table is not None and "spacecraft ephemeris" in sources:
        extra.update({k: v for k, v in sc.items() if k != "import_spacecraft"})
    datasets = kept_datasets(
        kept, planet, cut, chunk_s=chunk_s, gap_days=gap_days, extra_attrs=extra
    )
    out_dir = Path(out_dir)
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in first.detector)
    outs = [out_dir / f"{planet}_{i}_{safe}.nc" for i in range(1, len(datasets) + 1)]
    refuse_existing(outs, force)
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_group(outs, force=force, check=check) as tmps:
        for ds, tmp in zip(datasets, tmps, strict=True):
            write_tod(ds, tmp, force=True)
    return outs
