"""Synthetic focal planes of N detectors, for scaling studies (1000 detectors and more).

Detectors are spread uniformly over an annulus of the telescope frame's field (polar
angle ``theta_min_deg`` .. ``theta_max_deg`` from the boresight, all azimuths), in
channels taken in turn from ``channels``; each channel fixes the frequency, the FWHM,
the ellipticity, the NET and the sample rate, and every detector varies its FWHM and
ellipticity by a few per cent and its beam orientation uniformly (seeded, reproducible).
The defaults are LFI-like (the channel means of ``models/focalplanes/lfi.toml``).
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.config.focalplane import Detector, dumps, loads
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import refuse_existing, write_text_atomic

#: name: (frequency GHz, FWHM arcmin, ellipticity, NET uK s^1/2, sample rate Hz)
LFI_LIKE_CHANNELS = {
    "30GHz": (28.4, 33.16, 1.37, 148.1, 32.5),
    "44GHz": (44.1, 28.09, 1.25, 174.2, 46.5),
    "70GHz": (70.4, 13.08, 1.27, 152.0, 78.8),
}


def synthetic_detectors(
    n: int,
    *,
    seed: int = 0,
    channels: dict | None = None,
    theta_min_deg: float = 2.5,
    theta_max_deg: float = 5.5,
    spread: float = 0.03,
) -> list[Detector]:
    """``n`` synthetic detectors (see the module docstring).

    Parameters
    ----------
    n : int
        Number of detectors (>= 1).
    seed : int
        Seed of the positions and the beam scatter.
    channels : dict, optional
        ``name: (frequency_ghz, fwhm_arcmin, ellipticity, net_uk_sqrt_s, sample_rate_hz)``;
        default :data:`LFI_LIKE_CHANNELS`.
    theta_min_deg, theta_max_deg : float
        The annulus of beam centres (deg from the boresight).
    spread : float
        Relative scatter (1 sd) of FWHM and of ellipticity - 1.

    Returns
    -------
    list of Detector
    """
    if n < 1:
        raise BeamInferError(f"--n must be >= 1, got {n}")
    if not 0 <= theta_min_deg < theta_max_deg < 30:
        raise BeamInferError("need 0 <= theta_min_deg < theta_max_deg < 30")
    channels = channels or LFI_LIKE_CHANNELS
    names = list(channels)
    rng = np.random.default_rng([seed, 20])
    c2 = rng.uniform(
        math.cos(math.radians(theta_max_deg)), math.cos(math.radians(theta_min_deg)), n
    )
    theta = np.degrees(np.arccos(c2))
    phi = rng.uniform(0.0, 360.0, n)
    width = np.exp(spread * rng.standard_normal(n))
    ell = spread * rng.standard_normal(n)
    psi = rng.uniform(-90.0, 90.0, n)
    out = []
    for i in range(n):
        ch = names[i % len(names)]
        f, fwhm, e, net, rate = channels[ch]
        out.append(
            Detector(
                name=f"D{i:05d}",
                channel=ch,
                frequency_ghz=f,
                theta_deg=round(float(theta[i]), 6),
                phi_deg=round(float(phi[i]), 6),
                fwhm_arcmin=round(fwhm * float(width[i]), 5),
                ellipticity=round(max(1.0, 1.0 + (e - 1.0) * (1.0 + float(ell[i]))), 5),
                psi_ell_deg=round(float(psi[i]), 4),
                pol_angle_deg=0.0 if i % 2 == 0 else 90.0,
                net_uk_sqrt_s=net,
                sample_rate_hz=rate,
            )
        )
    return out


def synthetic_text(n: int, *, seed: int = 0, **options) -> str:
    """The TOML text of a synthetic focal plane (checked by parsing it back)."""
    dets = synthetic_detectors(n, seed=seed, **options)
    text = dumps(
        f"synthetic-{n}",
        f"beaminfer synthetic focal plane: {n} detectors, seed {seed}, LFI-like channels",
        dets,
    )
    loads(text, f"<synthetic focal plane {n}>")
    return text


def write_synthetic(path, n: int, *, seed: int = 0, force: bool = False):
    """Write :func:`synthetic_text` to ``path`` (atomically; refused if it exists, unless
    ``force``); returns the path."""
    refuse_existing([path], force)
    return write_text_atomic(path, synthetic_text(n, seed=seed))
