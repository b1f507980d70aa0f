"""External TOD -> beaminfer transit TODs: find the transits, keep the patch, write.

A sample is kept when the planet lies in front of the detector (z > 0) and within the
square patch of half-width h around the nominal beam centre (x*, y*) in the detector
frame, as the simulator keeps its samples. Kept samples further apart in time than
``gap_days`` belong to different transits.

Pointing model: with repointing rings (``ring`` and ``spin_axis`` in the input) the
Jacobians are the simulator's, d(x, y)/d(spin-axis offset along e1, e2) per ring. For
continuous scanning the samples are grouped in chunks of ``chunk_s`` seconds since the
file's epoch, written as ``ring``; each chunk's offset (d1, d2) is a small rotation of the
detector frame that moves its line of sight by d1 along x_T and d2 along y_T
(omega = d1 y_T - d2 x_T), so dx/dd1 = dy/dd2 = -z and the cross terms vanish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.constants import SECONDS_PER_DAY
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_group, refuse_existing
from beaminfer.formats.tod import FORMAT_NAME, FORMAT_VERSION, write_tod
from beaminfer.geometry.frames import pointing_jacobian
from beaminfer.geometry.scanning import ring_basis
from beaminfer.ingest import quaternions as quat
from beaminfer.ingest.external import ExternalTOD
from beaminfer.ingest.geometry import planet_in_frame
from beaminfer.instrument.planet_disc import disc_area_km2

#: Kept samples further apart than this belong to different transits (days).
TRANSIT_GAP_DAYS = 5.0
#: Default patch half-width (deg), the paper's.
PATCH_HALF_WIDTH_DEG = 4.15
#: Default chunk length of the continuous-scanning pointing model (s).
CHUNK_S = 3600.0
_ROMAN = {1: "I", 2: "II", 3: "III", 4: "IV", 5: "V", 6: "VI"}


#: The most transits one import may find: a planet crosses a detector's patch a few times a
#: year; more means ``gap_days`` cuts single transits into pieces (each a file).
MAX_TRANSITS = 100


def check_gap_days(gap_days, sample_rate_hz: float | None) -> None:
    """Refuse a ``gap_days`` that is not a positive number, or that is shorter than two
    sample steps (every sample would be a transit of its own, each a file).

    Raises
    ------
    BeamInferError
        Naming ``--gap-days``, the step and the default.
    """
    ok = isinstance(gap_days, int | float) and not isinstance(gap_days, bool)
    if not (ok and math.isfinite(gap_days) and gap_days > 0):
        raise BeamInferError(f"--gap-days must be a number > 0, got {gap_days!r}")
    if not (sample_rate_hz and math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        return
    gap_s, step_s = gap_days * SECONDS_PER_DAY, 1.0 / sample_rate_hz
    if gap_s < 2 * step_s:
        raise BeamInferError(
            f"--gap-days {gap_days:g} ({gap_s:.3g} s) is shorter than two sample steps "
            f"({2 * step_s:.3g} s): every sample would be a transit of its own; a transit lasts "
            f"days (default --gap-days {TRANSIT_GAP_DAYS:g})"
        )


def _segments(
    jd: np.ndarray, gap_days: float, sample_rate_hz: float | None = None
) -> list[np.ndarray]:
    """The kept samples (times ``jd``, days) split into transits at gaps > ``gap_days``.

    Raises
    ------
    BeamInferError
        :func:`check_gap_days`, or ``gap_days`` splits the samples into more than
        :data:`MAX_TRANSITS` transits (pieces of transits); before anything is made.
    """
    if not sample_rate_hz and jd.size > 1:  # the kept samples' own step
        sample_rate_hz = 1.0 / (float(np.median(np.diff(jd))) * SECONDS_PER_DAY or np.inf)
    check_gap_days(gap_days, sample_rate_hz)
    gap_s = gap_days * SECONDS_PER_DAY
    if jd.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(jd) > gap_days) + 1
    if breaks.size + 1 > MAX_TRANSITS:
        sizes = np.diff(np.concatenate([[0], breaks, [jd.size]]))
        raise BeamInferError(
            f"--gap-days {gap_days:g} ({gap_s:.3g} s) splits the kept samples into "
            f"{breaks.size + 1} transits (more than {MAX_TRANSITS}; the smallest has "
            f"{int(sizes.min())} samples): it is shorter than the gaps between the scans "
            f"of one transit; a transit lasts days (default --gap-days {TRANSIT_GAP_DAYS:g})"
        )
    return np.split(np.arange(jd.size), breaks)


def _smear(values: np.ndarray, t_s: np.ndarray, dt_s: float) -> np.ndarray:
    """Change of ``values`` over one sample: the mean slope to the neighbours closer than
    1.5 sample steps, times the step (one-sided at the ends of a run, 0 for a lone sample)."""
    if values.size < 2:
        return np.zeros_like(values)
    step = np.diff(t_s)
    near = step < 1.5 * dt_s
    slope = np.where(near, np.diff(values) / np.where(near, step, 1.0) * dt_s, 0.0)
    total = np.concatenate([[0.0], slope]) + np.concatenate([slope, [0.0]])
    count = np.concatenate([[0], near]).astype(int) + np.concatenate([near, [0]]).astype(int)
    return np.where(count > 0, total / np.maximum(count, 1), 0.0)


#: Default radius of the cut around the planet, in nominal FWHM (when the FWHM is known).
RADIUS_FWHM = 5.0


@dataclass(frozen=True)
class Cut:
    """Which samples an import keeps: the patch, and a radius around the beam centre.

    A sample is kept when the planet is in front of the detector, within the square
    patch |x - x*|, |y - y*| <= h, and (when ``radius_deg`` > 0) within ``radius_deg`` of
    the nominal beam centre (x*, y*, sqrt(1 - x*^2 - y*^2)) on the sky: the samples
    within that radius of the planet.

    Attributes
    ----------
    half_width_deg : float
        The patch's half-width h.
    radius_deg : float
        The radius; 0: the patch alone.
    fwhm_arcmin : float
        The nominal FWHM the radius was set from (0 when it was given in degrees or
        there is none).
    radius_fwhm : float
        The radius in FWHM (0 when not set from the FWHM).
    """

    half_width_deg: float = PATCH_HALF_WIDTH_DEG
    radius_deg: float = 0.0
    fwhm_arcmin: float = 0.0
    radius_fwhm: float = 0.0

    @classmethod
    def make(
        cls,
        half_width_deg: float = PATCH_HALF_WIDTH_DEG,
        *,
        radius_deg: float | None = None,
        radius_fwhm: float = RADIUS_FWHM,
        fwhm_arcmin: float = 0.0,
    ) -> Cut:
        """The cut of ``beaminfer import``'s options.

        ``radius_deg`` when given (0: no radius cut), else ``radius_fwhm`` times
        ``fwhm_arcmin`` when the FWHM is known (> 0), else the patch alone.
        """
        if not half_width_deg > 0:
            raise BeamInferError("--patch-half-width-deg must be > 0")
        if radius_deg is not None:
            if radius_deg < 0:
                raise BeamInferError("--radius-deg must be >= 0")
            return cls(half_width_deg, float(radius_deg))
        if fwhm_arcmin > 0 and radius_fwhm > 0:
            radius = radius_fwhm * fwhm_arcmin / 60.0
            return cls(half_width_deg, radius, float(fwhm_arcmin), float(radius_fwhm))
        if radius_fwhm < 0:
            raise BeamInferError("--radius-fwhm must be >= 0")
        return cls(half_width_deg)

    def attrs(self) -> dict:
        """The cut as ``import_cut*`` TOD attributes."""
        if self.radius_deg > 0:
            how = f"patch of half-width {self.half_width_deg:g} deg and {self.radius_deg:g} deg"
            how += " of the beam centre"
            if self.radius_fwhm > 0:
                how += f" ({self.radius_fwhm:g} x FWHM {self.fwhm_arcmin:g} arcmin)"
        else:
            how = f"patch of half-width {self.half_width_deg:g} deg"
        return {
            "import_cut": how,
            "import_cut_radius_deg": float(self.radius_deg),
            "import_cut_radius_fwhm": float(self.radius_fwhm),
            "import_cut_fwhm_arcmin": float(self.fwhm_arcmin),
        }


@dataclass
class Kept:
    """The samples of a TOD that pass a :class:`Cut`, with the planet seen there.

    Attributes
    ----------
    ext : ExternalTOD
        The kept samples only (no spacecraft positions: already used).
    g : numpy.ndarray, shape (k, 3)
        The planet's apparent unit directions (ecliptic).
    distance_km : numpy.ndarray, shape (k,)
        Its light-time-corrected distances.
    x, y : numpy.ndarray, shape (k,)
        Its direction cosines on x_T, y_T.
    n_read : int
        Samples read before the cut.
    """

    ext: ExternalTOD
    g: np.ndarray
    distance_km: np.ndarray
    x: np.ndarray
    y: np.ndarray
    n_read: int


def take(ext: ExternalTOD, idx) -> ExternalTOD:
    """The samples ``idx`` (indices or a boolean mask) of an external TOD."""

    def sub(a):
        return None if a is None else a[idx]

    return replace(
        ext,
        jd_tdb=ext.jd_tdb[idx],
        time_s=ext.time_s[idx],
        quat=ext.quat[idx],
        signal_mk=ext.signal_mk[idx],
        flags=ext.flags[idx],
        ring=sub(ext.ring),
        spin_axis=sub(ext.spin_axis),
        sc_pos_km=None,
        sc_jd_tdb=None,
    )


def cut_samples(
    ext: ExternalTOD, planet: str, cut: Cut, *, ephemeris="builtin", body=None, orbit=None
) -> Kept:
    """The samples of ``ext`` that pass ``cut`` (see :class:`Cut`).

    Parameters
    ----------
    ext : ExternalTOD
        The input.
    planet : str
        The planet.
    cut : Cut
        The patch and the radius.
    ephemeris : str
        "builtin", a DE name or a kernel path.
    body, orbit : optional
        The planet's table and the spacecraft's orbit
        (:func:`beaminfer.ingest.geometry.planet_in_frame`'s defaults when None).

    Returns
    -------
    Kept
    """
    h = math.radians(cut.half_width_deg)
    x_star, y_star = ext.beam_centre
    idx, g, dist, (x, y, z) = planet_in_frame(
        ext, planet, (x_star, y_star, h), ephemeris, body=body, orbit=orbit
    )
    if cut.radius_deg > 0:
        z_star = math.sqrt(max(0.0, 1.0 - x_star**2 - y_star**2))
        chord = np.sqrt((x - x_star) ** 2 + (y - y_star) ** 2 + (z - z_star) ** 2)
        inside = 2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0)) <= math.radians(cut.radius_deg)
        idx, g, dist, x, y = idx[inside], g[inside], dist[inside], x[inside], y[inside]
    return Kept(take(ext, idx), g, dist, x, y, ext.n)


def no_transit_error(source: str, planet: str, detector: str, cut: Cut, days: float):
    """The one-line error of an import that keeps no sample."""
    where = f"{cut.half_width_deg:g} deg patch"
    if cut.radius_deg > 0:
        where += f" (and {cut.radius_deg:g} deg radius)"
    return BeamInferError(
        f"{source}: no transit of {planet}: it never comes within the {where} of detector "
        f"{detector!r} in the file's {days:.3g} days"
    )


def kept_datasets(
    kept: Kept,
    planet: str,
    cut: Cut,
    *,
    chunk_s: float = CHUNK_S,
    gap_days: float = TRANSIT_GAP_DAYS,
    extra_attrs: dict | None = None,
) -> list:
    """The TOD Datasets, one per transit, of the kept samples (in time order)."""
    if not chunk_s > 0:
        raise BeamInferError("--chunk-s must be > 0")
    ext = kept.ext
    h = math.radians(cut.half_width_deg)
    attrs = {**cut.attrs(), "import_samples_read": int(kept.n_read), **(extra_attrs or {})}
    out = []
    segments = _segments(ext.jd_tdb, gap_days, getattr(ext, "sample_rate_hz", None))
    for number, seg in enumerate(segments, start=1):
        parts = (kept.g[seg], kept.distance_km[seg], kept.x[seg], kept.y[seg])
        ds = _dataset(ext, planet, number, seg, parts, h, chunk_s)
        ds.attrs.update(attrs)
        out.append(ds)
    return out


def transit_datasets(
    ext: ExternalTOD,
    planet: str,
    *,
    half_width_deg: float = PATCH_HALF_WIDTH_DEG,
    chunk_s: float = CHUNK_S,
    gap_days: float = TRANSIT_GAP_DAYS,
    ephemeris: str = "builtin",
    cut: Cut | None = None,
) -> list:
    """The beaminfer TOD Datasets of every transit of ``planet`` in an external TOD.

    Parameters
    ----------
    ext : ExternalTOD
        The input (:func:`beaminfer.ingest.generic.read_generic`,
        :func:`beaminfer.ingest.litebird.read_litebird`).
    planet : str
        The planet.
    half_width_deg : float
        Patch half-width h around the beam centre (when ``cut`` is not given).
    chunk_s : float
        Chunk length of the pointing model without rings.
    gap_days : float
        Gap that separates transits.
    ephemeris : str
        "builtin" or a JPL kernel.
    cut : Cut, optional
        The samples kept (default: the patch of half-width ``half_width_deg`` alone).

    Returns
    -------
    list of xarray.Dataset
        One TOD per transit, in time order.

    Raises
    ------
    BeamInferError
        No sample of the time span sees the planet in the patch.
    """
    cut = cut if cut is not None else Cut.make(half_width_deg, radius_deg=0.0)
    check_gap_days(gap_days, ext.sample_rate_hz)
    if not chunk_s > 0:
        raise BeamInferError("--patch-half-width-deg and --chunk-s must be > 0")
    kept = cut_samples(ext, planet, cut, ephemeris=ephemeris)
    if kept.ext.n == 0:
        span = (ext.jd_tdb[-1] - ext.jd_tdb[0]) if ext.n else 0.0
        raise no_transit_error(ext.source, planet, ext.detector, cut, span)
    return kept_datasets(kept, planet, cut, chunk_s=chunk_s, gap_days=gap_days)


def _dataset(ext, planet, number, sel, parts, h, chunk_s):
    import xarray as xr

    gs, d, x, y = parts
    ax, ay, _ = quat.axes(ext.quat[sel])
    t_s = ext.time_s[sel]
    if ext.ring is not None and ext.spin_axis is not None:
        ring = ext.ring[sel].astype(np.int64)
        e1, e2 = ring_basis(ext.spin_axis[sel])
        model = "rings"
    else:
        ring = np.floor(t_s / chunk_s).astype(np.int64)
        e1, e2 = ax, ay
        model = "chunks"
    jac = pointing_jacobian(gs, ax, ay, e1, e2)
    dt_s = 1.0 / ext.sample_rate_hz if ext.sample_rate_hz > 0 else float(np.median(np.diff(t_s)))
    mean_d = float(np.mean(d))
    event = f"{planet.capitalize()} {_ROMAN.get(number, str(number))}"
    from astropy.time import Time

    data = {
        "time_s": ("sample", t_s, {"units": "s", "long_name": "time since the file's epoch (TDB)"}),
        "ring": ("sample", ring, {"long_name": f"pointing {model} index"}),
        "circle": ("sample", np.zeros(sel.size, np.int32)),
        "x_t": ("sample", x, {"long_name": "planet direction cosine on x_T"}),
        "y_t": ("sample", y, {"long_name": "planet direction cosine on y_T"}),
        "distance_km": ("sample", d, {"units": "km"}),
        "total_mk": ("sample", ext.signal_mk[sel], {"units": "mK", "long_name": "signal (K_RJ)"}),
        "flags": ("sample", ext.flags[sel].astype(np.uint8)),
        "jac_x_d1": ("sample", jac[0], {"units": "1/rad"}),
        "jac_x_d2": ("sample", jac[1], {"units": "1/rad"}),
        "jac_y_d1": ("sample", jac[2], {"units": "1/rad"}),
        "jac_y_d2": ("sample", jac[3], {"units": "1/rad"}),
        "smear_x": ("sample", _smear(x, t_s, dt_s)),
        "smear_y": ("sample", _smear(y, t_s, dt_s)),
    }
    ds = xr.Dataset(data)
    ds.attrs = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "beaminfer_version": __version__,
        "title": f"beaminfer imported transit: {event}, detector {ext.detector}",
        "planet": planet,
        "transit_number": int(number),
        "event": event,
        "jd_start_tdb": ext.jd_epoch_tdb,
        "mission_start_tdb": Time(ext.jd_epoch_tdb, format="jd", scale="tdb").isot,
        "sampling": "imported",
        "sample_rate_hz": float(ext.sample_rate_hz),
        "patch_half_width_deg": math.degrees(h),
        "noise_sigma_mk": float(ext.noise_sigma_mk),
        "x_star_nominal": float(ext.beam_centre[0]),
        "y_star_nominal": float(ext.beam_centre[1]),
        "mean_distance_km": mean_d,
        "disc": "oblate",
        "disc_area_km2": disc_area_km2(planet, "oblate"),
        "n_rings": int(np.unique(ring).size),
        "import_pointing_model": model,
        "import_chunk_s": float(chunk_s) if model == "chunks" else 0.0,
        "import_light_time": int(ext.light_time),
        "import_aberration": int(ext.aberration),
        **ext.provenance,
    }
    return ds


def import_tod(
    ext: ExternalTOD,
    planet: str,
    out_dir,
    *,
    force: bool = False,
    check=None,
    **options,
) -> list[Path]:
    """Write one beaminfer TOD per transit of an external TOD into ``out_dir``.

    All or nothing, as ``beaminfer simulate``: the files are written to temporaries and
    renamed together, ``<planet>_<n>_<detector>.nc``.

    Parameters
    ----------
    ext : ExternalTOD
        The input.
    planet : str
        The planet.
    out_dir : path-like
        The output folder (made when missing).
    force : bool
        Overwrite existing files.
    check : callable, optional
        Called before the files are put in place (an interrupt latch's ``check``).
    **options
        ``half_width_deg``, ``chunk_s``, ``gap_days``, ``ephemeris`` of
        :func:`transit_datasets`.

    Returns
    -------
    list of Path
    """
    datasets = transit_datasets(ext, planet, **options)
    out_dir = Path(out_dir)
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in ext.detector)
    paths = [out_dir / f"{planet}_{i}_{safe}.nc" for i in range(1, len(datasets) + 1)]
    refuse_existing(paths, force)
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_group(paths, force=force, check=check) as tmps:
        for ds, tmp in zip(datasets, tmps, strict=True):
            write_tod(ds, tmp, force=True)
    return paths
