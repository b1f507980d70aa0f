"""Direct recovery of the main-beam shape from the transit samples (paper Sect. 3.2).

The samples of one or more TODs (`beaminfer.products.shape.read.normalise_tod`) are
binned on a regular grid of offsets from the beam centre (inverse-variance mean per
pixel); the map is in units of the peak. `shape_from_tods` is the whole computation of
``beaminfer shape``: the map, its noise levels, the summary and, with a fit file, the
comparison with the fitted Gaussian (and with the true beam for a grid-beam TOD). See
``docs/shape.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from beaminfer.constants import ARCMIN_PER_RAD
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import sha256_file
from beaminfer.formats.provenance import version_record
from beaminfer.instrument.beams import GaussianBeam
from beaminfer.products.shape.read import NormalisedSamples, normalise_tod, read_fit, true_grid_beam

__all__ = [
    "ACCURACY_1DB_SNR",
    "CONTOUR_DB",
    "PLOT_HALF_WIDTH_ARCMIN",
    "TRUE_STEP_ARCMIN",
    "BeamMap",
    "FitComparison",
    "ShapeResult",
    "bin_map",
    "snr_level_db",
    "gaussian_beam_model",
    "align_samples",
    "shape_from_tods",
]

#: S/N at which the 1-sigma error of a pixel is 1 dB: 1 / (10**0.1 - 1).
ACCURACY_1DB_SNR = 1.0 / (10.0**0.1 - 1.0)
#: Contour levels of the maps (dB of the peak), as the paper's Figs. 4-7.
CONTOUR_DB = (-3.0, -6.0, -10.0, -15.0, -20.0, -25.0, -30.0, -35.0)
#: Half width of the plots and of the true-vs-fit comparison grid.
PLOT_HALF_WIDTH_ARCMIN = 100.0
#: Step of the true-vs-fit comparison grid.
TRUE_STEP_ARCMIN = 1.0


@dataclass(frozen=True)
class BeamMap:
    """A binned beam map on offsets ``u = k_x p``, ``v = k_y p`` from the centre.

    Arrays are indexed ``[iv, iu]`` (FITS order: axis 1 = u along x_T).
    ``value`` and ``noise`` are in units of the peak (NaN where no sample fell).
    """

    u_arcmin: np.ndarray
    v_arcmin: np.ndarray
    value: np.ndarray
    noise: np.ndarray
    hits: np.ndarray
    x0: float
    y0: float
    pixel_arcmin: float

    @property
    def value_db(self) -> np.ndarray:
        """The map in dB of the peak (NaN where the value is not positive)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.value > 0, 10.0 * np.log10(self.value), np.nan)


def bin_map(
    samples: list[NormalisedSamples], pixel_arcmin: float, half_width_arcmin: float | None = None
) -> BeamMap:
    """Inverse-variance average of the samples' beam values per pixel.

    The offsets are each TOD's own (`NormalisedSamples.u_rad`); the map's centre
    ``(x0, y0)`` is the first TOD's. The grid covers all samples unless
    ``half_width_arcmin`` is given; pixel centres are at integer multiples of the pixel.
    """
    if not samples:
        raise BeamInferError("no TOD to map")
    if not (pixel_arcmin > 0 and math.isfinite(pixel_arcmin)):
        raise BeamInferError(f"pixel size must be > 0 arcmin, got {pixel_arcmin}")
    u = np.concatenate([s.u_rad for s in samples]) * ARCMIN_PER_RAD
    v = np.concatenate([s.v_rad for s in samples]) * ARCMIN_PER_RAD
    b = np.concatenate([s.b for s in samples])
    w = np.concatenate([s.sigma_b for s in samples]) ** -2.0
    if half_width_arcmin is None:
        half_width_arcmin = float(max(np.max(np.abs(u)), np.max(np.abs(v))))
    n = int(math.ceil(half_width_arcmin / pixel_arcmin - 0.5 - 1e-9))
    n = max(n, 0)
    iu = np.rint(u / pixel_arcmin).astype(np.int64) + n
    iv = np.rint(v / pixel_arcmin).astype(np.int64) + n
    m = 2 * n + 1
    keep = (iu >= 0) & (iu < m) & (iv >= 0) & (iv < m)
    flat = iv[keep] * m + iu[keep]
    sw = np.bincount(flat, w[keep], m * m).reshape(m, m)
    swb = np.bincount(flat, w[keep] * b[keep], m * m).reshape(m, m)
    hits = np.bincount(flat, None, m * m).reshape(m, m).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.where(hits > 0, swb / sw, np.nan)
        noise = np.where(hits > 0, 1.0 / np.sqrt(sw), np.nan)
    axis = pixel_arcmin * np.arange(-n, n + 1, dtype=np.float64)
    return BeamMap(
        axis, axis.copy(), value, noise, hits, samples[0].x0, samples[0].y0, pixel_arcmin
    )


def snr_level_db(bmap: BeamMap, snr: float = 1.0) -> float:
    """Beam level (dB of the peak) at which a pixel's S/N is ``snr``: ``snr`` x median noise.

    Parameters
    ----------
    bmap : BeamMap
        The map.
    snr : float
        The signal-to-noise ratio.

    Returns
    -------
    float
        ``10 log10(snr * median noise)``.
    """
    noise = bmap.noise[np.isfinite(bmap.noise)]
    if noise.size == 0:
        raise BeamInferError("the map has no pixel with data")
    return float(10.0 * math.log10(snr * float(np.median(noise))))


def gaussian_beam_model(fit: dict, x_t, y_t) -> np.ndarray:
    """Eq. 1 with a fit file's parameters at direction cosines (circular if no r/eps).

    Parameters
    ----------
    fit : dict
        A fit record (`beaminfer.products.shape.read.read_fit`).
    x_t, y_t : array_like
        Telescope-frame direction cosines.

    Returns
    -------
    ndarray
        The fitted Gaussian, peak 1.
    """
    p = fit["params"]
    return GaussianBeam(
        float(p["sigma_arcmin"]["value"]),
        float(p["r"]["value"]) if "r" in p else 1.0,
        float(p["eps_deg"]["value"]) if "eps_deg" in p else 0.0,
        float(p["x_star"]["value"]),
        float(p["y_star"]["value"]),
    ).response(x_t, y_t)


def align_samples(samples: list[NormalisedSamples]) -> list[NormalisedSamples]:
    """Samples of one beam, their offsets taken from the first TOD's centre.

    Parameters
    ----------
    samples : list of NormalisedSamples
        TODs of the same beam (the same nominal centre).

    Returns
    -------
    list of NormalisedSamples
        The same samples with offsets and centre of the first.

    Raises
    ------
    BeamInferError
        If a TOD is of another beam (its nominal centre differs).
    """
    a0 = samples[0].attrs
    for s in samples[1:]:
        same = all(
            abs(float(s.attrs[k]) - float(a0[k])) < 1e-9
            for k in ("x_star_nominal", "y_star_nominal")
        )
        if not same:
            raise BeamInferError(
                f"{s.path}: another beam (x_star_nominal, y_star_nominal differ from "
                f"{samples[0].path}); use --same-optics to align each beam on its centre"
            )
    x0, y0 = samples[0].x0, samples[0].y0
    return [
        replace(s, u_rad=s.u_rad + (s.x0 - x0), v_rad=s.v_rad + (s.y0 - y0), x0=x0, y0=y0)
        for s in samples
    ]


@dataclass(frozen=True)
class FitComparison:
    """The map against a fitted Gaussian (``--compare-fit``), and the true beam if known.

    Attributes
    ----------
    fit_file : str
        The fit file.
    j_fit : ndarray
        The fitted Gaussian on the map's pixels.
    fine_arcmin : ndarray or None
        Axis of the fine comparison grid (offsets), when the true beam is known.
    j_true, j_fine : ndarray or None
        The true beam and the fitted Gaussian on the fine grid.
    summary : dict
        What ``shape_summary.json`` records under ``compare_fit``.
    """

    fit_file: str
    j_fit: np.ndarray
    fine_arcmin: np.ndarray | None
    j_true: np.ndarray | None
    j_fine: np.ndarray | None
    summary: dict


@dataclass(frozen=True)
class ShapeResult:
    """Everything ``beaminfer shape`` writes.

    Attributes
    ----------
    samples : list of NormalisedSamples
        The TODs' samples, as mapped.
    bmap : BeamMap
        The binned map.
    snr1_db, accuracy_1db_db, snr3_db : float
        Beam levels where a pixel's S/N is 1, `ACCURACY_1DB_SNR` and 3.
    summary : dict
        The contents of ``shape_summary.json``.
    comparison : FitComparison or None
        The comparison with a fitted Gaussian, if asked for.
    """

    samples: list
    bmap: BeamMap
    snr1_db: float
    accuracy_1db_db: float
    snr3_db: float
    summary: dict
    comparison: FitComparison | None = None


def _compare(bmap: BeamMap, first_attrs: dict, fit: dict, fit_file: str) -> FitComparison:
    uu, vv = np.meshgrid(bmap.u_arcmin, bmap.v_arcmin, indexing="xy")
    xt = bmap.x0 + uu * np.pi / 10800
    yt = bmap.y0 + vv * np.pi / 10800
    j_fit = gaussian_beam_model(fit, xt, yt)
    summary = {"fit_file": fit_file, "model": fit.get("model")}
    if str(first_attrs.get("beam_kind", "")) != "grid":
        return FitComparison(fit_file, j_fit, None, None, None, summary)
    true = true_grid_beam(first_attrs)
    fine = TRUE_STEP_ARCMIN * np.arange(
        -PLOT_HALF_WIDTH_ARCMIN,
        PLOT_HALF_WIDTH_ARCMIN + 0.5 * TRUE_STEP_ARCMIN,
        TRUE_STEP_ARCMIN,
    )
    fu, fv = np.meshgrid(fine, fine, indexing="xy")
    fx = bmap.x0 + fu * np.pi / 10800
    fy = bmap.y0 + fv * np.pi / 10800
    j_fine = gaussian_beam_model(fit, fx, fy)
    # the true beam normalised to its own peak, as the fitted Gaussian is
    j_true = true.response(fx, fy)
    resid = j_true - j_fine
    inside = j_true >= 10 ** (-2.0)
    summary.update(
        {
            "true_beam_source": str(first_attrs.get("grid_source", "")),
            "max_abs_residual_peak": float(np.max(np.abs(resid))),
            "rms_residual_above_-20db_peak": float(np.sqrt(np.mean(resid[inside] ** 2))),
            "max_abs_residual_above_-20db_peak": float(np.max(np.abs(resid[inside]))),
        }
    )
    return FitComparison(fit_file, j_fit, fine, j_true, j_fine, summary)


def shape_from_tods(
    tods,
    *,
    pixel_arcmin: float = 5.0,
    half_width_arcmin: float | None = None,
    same_optics: bool = False,
    fit=None,
    compare_fit=None,
) -> ShapeResult:
    """The beam map recovered directly from the samples of transit TODs.

    Parameters
    ----------
    tods : sequence of path-like
        TOD files: transits, radiometers, beams.
    pixel_arcmin : float
        Map pixel size.
    half_width_arcmin : float, optional
        Map half width (default: all samples).
    same_optics : bool
        The TODs are of different beams with the same optics: align each on its own
        centre (without it all TODs must share the nominal beam centre).
    fit : path-like, optional
        A ``beaminfer fit`` file giving r_k and the centre of each TOD, instead of the
        TOD's own peak.
    compare_fit : path-like, optional
        A ``beaminfer fit`` file to compare the map (and a grid beam's true beam) with.

    Returns
    -------
    ShapeResult
        The map, its noise levels, the summary and the comparison.

    Raises
    ------
    BeamInferError
        No TOD, a bad pixel size, unreadable inputs, or TODs of different beams
        without ``same_optics``.
    """
    if not tods:
        raise BeamInferError("shape: no TOD file given")
    if not (pixel_arcmin > 0 and math.isfinite(pixel_arcmin)):
        raise BeamInferError(f"--pixel-arcmin must be > 0, got {pixel_arcmin}")
    fit_rec = read_fit(fit) if fit else None
    cmp_rec = read_fit(compare_fit) if compare_fit else None
    samples = [normalise_tod(p, fit_rec) for p in tods]
    if not same_optics:
        samples = align_samples(samples)
    bmap = bin_map(samples, pixel_arcmin, half_width_arcmin)
    snr1 = snr_level_db(bmap, 1.0)
    acc1 = snr_level_db(bmap, ACCURACY_1DB_SNR)
    summary = {
        **version_record(),
        "command": "shape",
        "inputs": [
            {
                "path": s.path,
                "sha256": sha256_file(s.path),
                "event": str(s.attrs.get("event", "")),
                "seed": int(s.attrs.get("seed", -1)),
                "r_k_mk": s.r_k_mk,
                "centre": [s.x0, s.y0],
                "normalisation": s.source,
            }
            for s in samples
        ],
        "same_optics": bool(same_optics),
        "fit_file": None if fit is None else str(fit),
        "pixel_arcmin": bmap.pixel_arcmin,
        "map_shape": list(bmap.value.shape),
        "centre": [bmap.x0, bmap.y0],
        "pixels_with_data": int(np.sum(bmap.hits > 0)),
        "median_noise_peak": float(np.nanmedian(bmap.noise)),
        "snr1_level_db": snr1,
        "accuracy_1db_level_db": acc1,
    }
    comparison = None
    if cmp_rec is not None:
        comparison = _compare(bmap, samples[0].attrs, cmp_rec, str(compare_fit))
        summary["compare_fit"] = comparison.summary
    return ShapeResult(samples, bmap, snr1, acc1, snr_level_db(bmap, 3.0), summary, comparison)
