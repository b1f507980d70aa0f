"""Gaussian main beams in the telescope field-of-view plane (paper Eq. 1).

J(x, y) = exp(-1/2 (R u)^T diag(sigma_+^-2, sigma_-^-2) (R u)), u = (x - x*, y - y*),
R = [[cos e, sin e], [-sin e, cos e]]: the major axis (sigma_+) lies at angle e
from x_T towards y_T. sigma = sqrt(sigma_+ sigma_-), r = sigma_+ / sigma_- >= 1.

The functions take an array namespace ``xp`` (numpy or jax.numpy) so the same
physics serves the simulator and the NumPyro model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.constants import RAD_PER_ARCMIN


def gaussian_response(x, y, x_star, y_star, sigma_plus_rad, sigma_minus_rad, eps_rad, xp=np):
    """Elliptical Gaussian response, normalised to 1 at the centre (Eq. 1)."""
    u1 = x - x_star
    u2 = y - y_star
    c, s = xp.cos(eps_rad), xp.sin(eps_rad)
    a = c * u1 + s * u2
    b = -s * u1 + c * u2
    return xp.exp(-0.5 * ((a / sigma_plus_rad) ** 2 + (b / sigma_minus_rad) ** 2))


def sigma_pm_rad(sigma_arcmin: float, r: float) -> tuple[float, float]:
    """(sigma_+, sigma_-) in radians from sigma = sqrt(sigma_+ sigma_-) and r = sigma_+/sigma_-."""
    sigma = sigma_arcmin * RAD_PER_ARCMIN
    return sigma * math.sqrt(r), sigma / math.sqrt(r)


def fwhm_from_sigma(sigma):
    """FWHM = sigma sqrt(8 ln 2)."""
    return sigma * math.sqrt(8.0 * math.log(2.0))


@dataclass(frozen=True)
class GaussianBeam:
    """An elliptical (r > 1) or circular (r = 1) Gaussian main beam, off axis at (x*, y*)."""

    sigma_arcmin: float
    r: float = 1.0
    eps_deg: float = 0.0
    x_star: float = -5.76035e-2
    y_star: float = 7.91971e-2

    @property
    def sigma_plus_rad(self) -> float:
        return sigma_pm_rad(self.sigma_arcmin, self.r)[0]

    @property
    def sigma_minus_rad(self) -> float:
        return sigma_pm_rad(self.sigma_arcmin, self.r)[1]

    @property
    def omega_main_sr(self) -> float:
        """Main-beam solid angle 2 pi sigma_+ sigma_- (small-angle, in the x_T-y_T plane)."""
        return 2.0 * math.pi * self.sigma_plus_rad * self.sigma_minus_rad

    def response(self, x_t, y_t):
        """Response at absolute direction cosines (x_T, y_T), peak 1."""
        return gaussian_response(
            np.asarray(x_t),
            np.asarray(y_t),
            self.x_star,
            self.y_star,
            self.sigma_plus_rad,
            self.sigma_minus_rad,
            math.radians(self.eps_deg),
        )
