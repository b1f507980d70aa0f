"""Reading the shape command's inputs: TODs turned into beam samples, fit files, true beams.

Inverting Eq. 1-2: a sample ``T_i = r_k (<d>/d_i)^2 J(x_i, y_i) + n_i`` gives the beam
at the planet's direction, ``b_i = T_i / (r_k (<d>/d_i)^2)`` with noise
``sigma / (r_k (<d>/d_i)^2)``. The samples of one or more TODs are binned on a regular
grid of offsets from the beam centre (inverse-variance mean per pixel); the map is in
units of the peak. ``r_k`` and the beam centre come from each TOD's own peak (a
quadratic fit to ln T of the samples above 0.3 of the maximum, exact for a Gaussian
peak) or from a MAP fit file (``beaminfer fit``). See ``docs/shape.md``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.beams.scenario import scenario_beam
from beaminfer.config.scenario import embedded_scenario
from beaminfer.constants import ARCMIN_PER_RAD, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError, TODError
from beaminfer.formats.files import sha256_file
from beaminfer.formats.tod import read_tod

__all__ = [
    "NormalisedSamples",
    "peak_estimate",
    "read_fit",
    "normalise_tod",
    "true_grid_beam",
]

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


def true_grid_beam(attrs: dict):
    """The true grid beam of a TOD: its embedded scenario with the recorded beam file.

    Parameters
    ----------
    attrs : dict
        The TOD's attributes (``scenario_toml``, ``grid_source``, ``grid_sha256``).

    Returns
    -------
    GridBeam
        The beam the TOD was simulated with.

    Raises
    ------
    BeamInferError
        If the beam file is gone or changed since the simulation (sha256).
    """
    src = str(attrs.get("grid_source", ""))
    if not src or not Path(src).is_file():
        raise BeamInferError(f"--compare-fit: the TOD's beam file {src!r} is not available")
    want = str(attrs.get("grid_sha256", ""))
    if want and sha256_file(src) != want:
        raise BeamInferError(f"--compare-fit: {src} changed since the simulation (sha256)")
    sc = embedded_scenario(attrs)
    if sc is None:
        raise BeamInferError("--compare-fit: the TOD carries no scenario text")
    sc = dataclasses.replace(sc, beam=dataclasses.replace(sc.beam, grid_file=src))
    return scenario_beam(sc)
