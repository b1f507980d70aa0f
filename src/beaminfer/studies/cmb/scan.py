"""Scan circles for the CMB-convolution study: the scanning law in its simple-circle mode.

Sky frame: ecliptic Cartesian axes. The spin axis of circle k lies in the ecliptic at
longitude ``lon0_deg + k * spin_step_arcmin`` (the ``"fixed_step"`` law,
:func:`beaminfer.geometry.scanning.fixed_step_axes`); the boresight p sits at
``alpha_deg`` from the spin axis s and turns about it right-handedly with the spin
phase omega (:mod:`beaminfer.geometry.circles`),

    p(omega) = cos(alpha) s + sin(alpha) (cos(omega) n + sin(omega) s x n),

n the ecliptic north pole (omega = 0: boresight on the northern side): for an axis in
the ecliptic, (n, s x n) is the ring basis (e1, e2) of
:func:`beaminfer.geometry.scanning.ring_basis`. The telescope frame is z_T = p,
x_T = unit(s - (s.p) p), y_T = z_T x x_T (:func:`beaminfer.geometry.frames.telescope_frame`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.geometry import circles
from beaminfer.geometry.scanning import fixed_step_axes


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
        """Number of samples N."""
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

    Returns
    -------
    ScanSamples
        The circles one after the other, each from spin phase 0.
    """
    alpha = np.deg2rad(float(alpha_deg))
    if not 0.0 < alpha < np.pi:
        raise BeamInferError(f"alpha_deg must lie in (0, 180), got {alpha_deg}")
    n_circles = int(n_circles)
    if n_circles < 1:
        raise BeamInferError(f"n_circles must be >= 1, got {n_circles}")
    if not float(sample_step_arcmin) > 0.0:
        raise BeamInferError(f"sample_step_arcmin must be positive, got {sample_step_arcmin}")
    n_per = circles.samples_per_circle(alpha, float(sample_step_arcmin))
    if n_per < 3:
        raise BeamInferError("sample_step_arcmin too large: fewer than 3 samples per circle")
    omega = circles.spin_phases(n_per)
    spin = fixed_step_axes(
        np.deg2rad(float(lon0_deg)), np.arange(n_circles), float(spin_step_arcmin)
    )
    x_t, y_t, z_t = circles.circle_frames(spin, alpha, omega)
    return ScanSamples(
        x_t=x_t.reshape(-1, 3),
        y_t=y_t.reshape(-1, 3),
        z_t=z_t.reshape(-1, 3),
        circle=np.repeat(np.arange(n_circles), n_per),
        spin_phase_deg=np.tile(np.rad2deg(omega), n_circles),
    )
