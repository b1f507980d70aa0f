"""Direct recovery of the main-beam shape from the transit samples (paper Sect. 3.2).

Inverting Eq. 1-2: a sample ``T_i = r_k (<d>/d_i)^2 J(x_i, y_i) + n_i`` gives the beam
at the planet's direction, ``b_i = T_i / (r_k (<d>/d_i)^2)`` with noise
``sigma / (r_k (<d>/d_i)^2)``. The samples of one or more TODs are binned on a regular
grid of offsets from the beam centre (inverse-variance mean per pixel); the map is in
units of the peak. ``r_k`` and the beam centre come from each TOD's own peak (a
quadratic fit to ln T of the samples above 0.3 of the maximum, exact for a Gaussian
peak) or from a MAP fit file (``beaminfer fit``). See ``docs/shape.md``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.constants import ARCMIN_PER_RAD, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError, TODError

__all__ = [
    "NormalisedSamples",
    "BeamMap",
    "peak_estimate",
    "read_fit",
    "normalise_tod",
    "bin_map",
    "snr_level_db",
    "gaussian_beam_model",
    "ACCURACY_1DB_SNR",
]

#: S/N at which the 1-sigma error of a pixel is 1 dB: 1 / (10**0.1 - 1).
ACCURACY_1DB_SNR = 1.0 / (10.0**0.1 - 1.0)
PEAK_FRACTION = 0.3  # about -5 dB: >= 3 samples per ring across the lobe at 11' steps


@dataclass(frozen=True)
class NormalisedSamples:
    """One TOD's samples as beam values (units of the peak) at offsets from its centre.

    Attributes
    ----------
    path : str
        The TOD file.
    u_rad, v_rad : ndarray
        ``x_T - x0``, ``y_T - y0`` of each good sample.
    b : ndarray
        Beam estimate ``T / (r_k (<d>/d)^2)``.
    sigma_b : ndarray
        Its noise rms.
    x0, y0 : float
        Centre used (direction cosines).
    r_k_mk : float
        Peak signal at the mean distance.
    source : str
        ``"peak"`` or ``"fit:<file>"``.
    """

    path: str
    u_rad: np.ndarray
    v_rad: np.ndarray
    b: np.ndarray
    sigma_b: np.ndarray
    x0: float
    y0: float
    r_k_mk: float
    source: str
    attrs: dict = field(default_factory=dict, repr=False)


def peak_estimate(x, y, t, sigma, fraction: float = PEAK_FRACTION) -> tuple[float, float, float]:
    """Peak position ``(x0, y0)`` and value of samples ``t`` of a beam-shaped signal.

    Weighted least-squares fit of ``ln t = quadratic(x, y)`` to the samples above
    ``fraction`` x the maximum (weights ``(t/sigma)^2``); exact for a Gaussian peak.
    """
    x, y, t = (np.asarray(a, np.float64) for a in (x, y, t))
    sigma = np.broadcast_to(np.asarray(sigma, np.float64), t.shape)
    i = int(np.argmax(t))
    if not t[i] > 0:
        raise BeamInferError("no positive signal: cannot find the beam peak")
    sel = t > fraction * t[i]
    if sel.sum() < 6:
        raise BeamInferError(
            f"only {int(sel.sum())} samples above {fraction:g} of the peak: cannot fit it "
            "(need 6; give the peak with --fit)"
        )
    a = (x[sel] - x[i]) * ARCMIN_PER_RAD
    c = (y[sel] - y[i]) * ARCMIN_PER_RAD
    w = t[sel] / sigma[sel]
    design = np.stack([np.ones_like(a), a, c, a * a, a * c, c * c], axis=1)
    coef = np.linalg.lstsq(design * w[:, None], np.log(t[sel]) * w, rcond=None)[0]
    hess = np.array([[2 * coef[3], coef[4]], [coef[4], 2 * coef[5]]])
    if not (np.linalg.det(hess) > 0 and hess[0, 0] < 0):
        raise BeamInferError("the samples near the maximum do not form a peak")
    d = np.linalg.solve(hess, -coef[1:3])
    log_peak = coef[0] + 0.5 * coef[1:3] @ d
    return (
        float(x[i] + d[0] * RAD_PER_ARCMIN),
        float(y[i] + d[1] * RAD_PER_ARCMIN),
        float(math.exp(log_peak)),
    )


def read_fit(path) -> dict:
    """A ``beaminfer fit`` JSON file: its parameters and inputs, validated."""
    p = Path(path)
    if not p.is_file():
        raise BeamInferError(f"fit file not found: {p}")
    try:
        rec = json.loads(p.read_text())
        params = rec["params"]
        for k in ("sigma_arcmin", "x_star", "y_star", "r_k_mk"):
            params[k]["value"]
    except (ValueError, KeyError, TypeError):
        raise BeamInferError(
            f"{p}: not a beaminfer fit file (needs params.sigma_arcmin, x_star, y_star, r_k_mk)"
        ) from None
    rec["_path"] = str(p)
    return rec


def _fit_index(fit: dict, tod_path: str) -> int:
    from beaminfer.formats.files import sha256_file

    sha = sha256_file(tod_path)
    for i, inp in enumerate(fit.get("inputs", [])):
        if inp.get("sha256") == sha:
            return i
    files = [str(Path(f).resolve()) for f in fit.get("files", [])]
    if str(Path(tod_path).resolve()) in files:
        return files.index(str(Path(tod_path).resolve()))
    raise BeamInferError(f"{fit['_path']}: was not fitted to {tod_path} (no matching input)")


def normalise_tod(path, fit: dict | None = None) -> NormalisedSamples:
    """Read a TOD and turn its samples into beam values (see the module notes)."""
    from beaminfer.formats.tod import read_tod

    ds = read_tod(path)
    good = ds.flags.values == 0
    if not good.any():
        raise TODError(f"{path}: every sample is flagged")
    x, y = ds.x_t.values[good], ds.y_t.values[good]
    d = ds.distance_km.values[good]
    corr = (float(ds.attrs["mean_distance_km"]) / d) ** 2
    sigma = float(ds.attrs["noise_sigma_mk"])
    t = ds.total_mk.values[good]
    if fit is None:
        x0, y0, r_k = peak_estimate(x, y, t / corr, sigma / corr)
        source = "peak"
    else:
        i = _fit_index(fit, str(path))
        rk = fit["params"]["r_k_mk"]["value"]
        r_k = float(rk[i] if isinstance(rk, list) else rk)
        x0 = float(fit["params"]["x_star"]["value"])
        y0 = float(fit["params"]["y_star"]["value"])
        source = f"fit:{fit['_path']}"
    scale = r_k * corr
    return NormalisedSamples(
        str(path),
        x - x0,
        y - y0,
        t / scale,
        sigma / scale,
        x0,
        y0,
        r_k,
        source,
        dict(ds.attrs),
    )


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
    """Beam level (dB of the peak) at which a pixel's S/N is ``snr``: ``snr`` x median noise."""
    noise = bmap.noise[np.isfinite(bmap.noise)]
    if noise.size == 0:
        raise BeamInferError("the map has no pixel with data")
    return float(10.0 * math.log10(snr * float(np.median(noise))))


def gaussian_beam_model(fit: dict, x_t, y_t) -> np.ndarray:
    """Eq. 1 with a fit file's parameters at direction cosines (circular if no r/eps)."""
    p = fit["params"]
    sigma = float(p["sigma_arcmin"]["value"]) * RAD_PER_ARCMIN
    r = float(p["r"]["value"]) if "r" in p else 1.0
    eps = math.radians(float(p["eps_deg"]["value"])) if "eps_deg" in p else 0.0
    sp, sm = sigma * math.sqrt(r), sigma / math.sqrt(r)
    du = np.asarray(x_t) - float(p["x_star"]["value"])
    dv = np.asarray(y_t) - float(p["y_star"]["value"])
    c, s = math.cos(eps), math.sin(eps)
    a = c * du + s * dv
    bb = -s * du + c * dv
    return np.exp(-0.5 * ((a / sp) ** 2 + (bb / sm) ** 2))
