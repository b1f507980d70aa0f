"""Gaussian main beams in the telescope field-of-view plane (paper Eq. 1).

J(x, y) = exp(-1/2 (R u)^T diag(sigma_+^-2, sigma_-^-2) (R u)), u = (x - x*, y - y*),
R = [[cos e, sin e], [-sin e, cos e]]: the major axis (sigma_+) lies at angle e
from x_T towards y_T. sigma = sqrt(sigma_+ sigma_-), r = sigma_+ / sigma_- >= 1.

`gaussian_response` is Eq. 1 in this principal-axis form: the simulator evaluates it
through `GaussianBeam`, and the tabulated beams (`GridBeam.elliptical_gaussian`, the
main-lobe fit), the CMB beam coefficients and the shape command's fitted beam call it.
It evaluates the Gaussian family's principal-axis form,
:func:`beaminfer.beams.gaussian.axes_response`, with numpy; the inference evaluates the
family's shape-coordinate form of the same Eq. 1 with JAX (`beaminfer.infer.physics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.beams import gaussian
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN


def gaussian_response(x, y, x_star, y_star, sigma_plus_rad, sigma_minus_rad, eps_rad):
    """Elliptical Gaussian response, normalised to 1 at the centre (Eq. 1).

    Parameters
    ----------
    x, y : array_like
        Direction cosines (or offsets, with ``x_star = y_star = 0``).
    x_star, y_star : float or array_like
        Beam centre.
    sigma_plus_rad, sigma_minus_rad : float
        Dispersions along the major and the minor axis.
    eps_rad : float
        Angle of the major axis from x_T towards y_T.

    Returns
    -------
    ndarray
        J at (x, y), peak 1.
    """
    return gaussian.axes_response(
        x - x_star, y - y_star, sigma_plus_rad, sigma_minus_rad, eps_rad, np
    )


def sigma_pm_rad(sigma_arcmin: float, r: float) -> tuple[float, float]:
    """Dispersions along the principal axes from the beam sigma and the axis ratio.

    Parameters
    ----------
    sigma_arcmin : float
        sigma = sqrt(sigma_+ sigma_-), in arcmin.
    r : float
        Axis ratio sigma_+ / sigma_-.

    Returns
    -------
    tuple of float
        (sigma_+, sigma_-) in radians.
    """
    sigma = sigma_arcmin * RAD_PER_ARCMIN
    return sigma * math.sqrt(r), sigma / math.sqrt(r)


@dataclass(frozen=True)
class GaussianBeam:
    """An elliptical (r > 1) or circular (r = 1) Gaussian main beam, off axis at (x*, y*).

    Attributes
    ----------
    sigma_arcmin : float
        sigma = sqrt(sigma_+ sigma_-).
    r : float
        Axis ratio sigma_+ / sigma_-.
    eps_deg : float
        Angle of the major axis from x_T towards y_T.
    x_star, y_star : float
        Beam centre in telescope direction cosines (default: the design centre).
    """

    sigma_arcmin: float
    r: float = 1.0
    eps_deg: float = 0.0
    x_star: float = DESIGN_X_STAR
    y_star: float = DESIGN_Y_STAR

    @property
    def sigma_plus_rad(self) -> float:
        """Dispersion along the major axis (rad)."""
        return sigma_pm_rad(self.sigma_arcmin, self.r)[0]

    @property
    def sigma_minus_rad(self) -> float:
        """Dispersion along the minor axis (rad)."""
        return sigma_pm_rad(self.sigma_arcmin, self.r)[1]

    @property
    def omega_main_sr(self) -> float:
        """Main-beam solid angle 2 pi sigma_+ sigma_- (small-angle, in the x_T-y_T plane)."""
        return 2.0 * math.pi * self.sigma_plus_rad * self.sigma_minus_rad

    def response(self, x_t, y_t):
        """Response at absolute direction cosines (x_T, y_T), peak 1.

        Parameters
        ----------
        x_t, y_t : array_like
            Telescope-frame direction cosines.

        Returns
        -------
        ndarray
            J (Eq. 1).
        """
        return gaussian_response(
            np.asarray(x_t),
            np.asarray(y_t),
            self.x_star,
            self.y_star,
            self.sigma_plus_rad,
            self.sigma_minus_rad,
            math.radians(self.eps_deg),
        )
