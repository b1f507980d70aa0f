"""Self-contained scan circles for the CMB-convolution study (a prototype of the scanning law).

This module exists so the convolution study runs before the package's full
scanning geometry (``beaminfer.geometry``) is wired in; it follows the same
telescope-frame convention. Sky frame: ecliptic Cartesian axes. The spin axis
of circle k lies in the ecliptic at longitude ``lon0_deg + k * spin_step_arcmin``;
the boresight p sits at ``alpha_deg`` from the spin axis s and turns about it
right-handedly with the spin phase omega,

    p(omega) = cos(alpha) s + sin(alpha) (cos(omega) n + sin(omega) s x n),

n the ecliptic north pole (omega = 0: boresight on the northern side). The
telescope frame is z_T = p, x_T = unit(s - (s.p) p), y_T = z_T x x_T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError


@dataclass(frozen=True)
class ScanSamples:
    """Telescope frames of the samples of a few scan circles, in the sky frame.

    Attributes
    ----------
    x_t, y_t, z_t : numpy.ndarray, shape (N, 3)
        Telescope axes of each sample.
    circle : numpy.ndarray of int, shape (N,)
        Index of the circle of each sample (0, 1, ...).
    spin_phase_deg : numpy.ndarray, shape (N,)
        Spin phase omega of each sample.
    """

    x_t: np.ndarray
    y_t: np.ndarray
    z_t: np.ndarray
    circle: np.ndarray
    spin_phase_deg: np.ndarray

    @property
    def n_samples(self) -> int:
        return int(self.circle.size)


def scan_circles(
    *,
    alpha_deg: float = 80.0,
    n_circles: int = 3,
    spin_step_arcmin: float = 2.5,
    sample_step_arcmin: float = 5.0,
    lon0_deg: float = 0.0,
) -> ScanSamples:
    """Adjacent scan circles with the spin axis repointed along the ecliptic.

    Parameters
    ----------
    alpha_deg : float
        Angle between spin axis and boresight (paper Sect. 3.2: 80 deg).
    n_circles : int
        Number of circles (the paper's Figs. 8-10: three).
    spin_step_arcmin : float
        Spin-axis shift between circles (paper: 2.5 arcmin every hour).
    sample_step_arcmin : float
        Boresight arc between samples; the number per circle is
        round(360 deg sin(alpha) / step). 5 arcmin (the paper's Sect. 3.1
        oversampling) gives 4254 samples per circle at alpha = 80 deg.
    lon0_deg : float
        Ecliptic longitude of the first spin axis.
    """
    alpha = np.deg2rad(float(alpha_deg))
    if not 0.0 < alpha < np.pi:
        raise BeamInferError(f"alpha_deg must lie in (0, 180), got {alpha_deg}")
    n_circles = int(n_circles)
    if n_circles < 1:
        raise BeamInferError(f"n_circles must be >= 1, got {n_circles}")
    step = float(sample_step_arcmin) * RAD_PER_ARCMIN
    if not step > 0.0:
        raise BeamInferError(f"sample_step_arcmin must be positive, got {sample_step_arcmin}")
    n_per = int(round(2.0 * np.pi * np.sin(alpha) / step))
    if n_per < 3:
        raise BeamInferError("sample_step_arcmin too large: fewer than 3 samples per circle")
    omega = 2.0 * np.pi * np.arange(n_per) / n_per
    north = np.array([0.0, 0.0, 1.0])
    xs, ys, zs, circ, phase = [], [], [], [], []
    for k in range(n_circles):
        lon = np.deg2rad(float(lon0_deg)) + k * float(spin_step_arcmin) * RAD_PER_ARCMIN
        s = np.array([np.cos(lon), np.sin(lon), 0.0])
        e2 = np.cross(s, north)
        p = (
            np.cos(alpha) * s[None, :]
            + np.sin(alpha) * np.cos(omega)[:, None] * north[None, :]
            + np.sin(alpha) * np.sin(omega)[:, None] * e2[None, :]
        )
        x = s[None, :] - (p @ s)[:, None] * p
        x /= np.linalg.norm(x, axis=1)[:, None]
        y = np.cross(p, x)
        xs.append(x)
        ys.append(y)
        zs.append(p)
        circ.append(np.full(n_per, k))
        phase.append(np.rad2deg(omega))
    return ScanSamples(
        x_t=np.concatenate(xs),
        y_t=np.concatenate(ys),
        z_t=np.concatenate(zs),
        circle=np.concatenate(circ),
        spin_phase_deg=np.concatenate(phase),
    )
