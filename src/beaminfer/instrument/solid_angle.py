"""Main-beam solid angles on the sphere, not in the x_T-y_T plane.

A beam given as a response J(x, y) of the telescope direction cosines covers the solid
angle

    Omega = integral J(x, y) dOmega = integral J(x, y) dx dy / z,   z = sqrt(1 - x^2 - y^2),

since dOmega = dx dy / z on the hemisphere z > 0. The paper's Omega_main = 2 pi sigma_+
sigma_- is the plane integral (z = 1). For a beam centred off axis at (x*, y*) the
sphere integral is larger by about 1 / z* (0.483 % at the paper's design centre).

For the elliptical Gaussian of Eq. 1 with covariance C (principal dispersions sigma_+,
sigma_- at angle eps), the Gaussian average of 1/z to second order in the beam size is

    <1/z> = f + 1/2 tr(H C),   f = (1 - rho^2)^(-1/2), rho^2 = x*^2 + y*^2,
    H_ij = delta_ij f^3 + 3 x_i x_j f^5,

so Omega_sphere = 2 pi sigma_+ sigma_- <1/z>; the next term is O(sigma^4): 1e-9 relative at
sigma = 14', 1e-7 at sigma_+ = 42'. :func:`sphere_solid_angle_sr` integrates any response
numerically and is the independent check of the closed form.
"""

from __future__ import annotations

import numpy as np


def gaussian_sphere_factor(sigma_plus_rad, sigma_minus_rad, eps_rad, x_star, y_star):
    """Omega_sphere / Omega_plane of an elliptical Gaussian beam: <1/z> over the beam.

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad : float or array_like
        Principal dispersions (rad, in direction cosines).
    eps_rad : float or array_like
        Angle of the major axis from x_T towards y_T.
    x_star, y_star : float or array_like
        Beam centre (direction cosines). Arrays broadcast (one value per posterior draw).

    Returns
    -------
    numpy.ndarray
        The factor (>= 1 off axis), to second order in sigma.
    """
    sp, sm = np.asarray(sigma_plus_rad, float), np.asarray(sigma_minus_rad, float)
    c, s = np.cos(eps_rad), np.sin(eps_rad)
    cxx = (c * sp) ** 2 + (s * sm) ** 2
    cyy = (s * sp) ** 2 + (c * sm) ** 2
    cxy = c * s * (sp**2 - sm**2)
    x, y = np.asarray(x_star, float), np.asarray(y_star, float)
    f = 1.0 / np.sqrt(1.0 - x**2 - y**2)
    f3, f5 = f**3, f**5
    trace = cxx * (f3 + 3 * x * x * f5) + cyy * (f3 + 3 * y * y * f5) + 2 * cxy * 3 * x * y * f5
    return f + 0.5 * trace


def gaussian_sphere_solid_angle_sr(sigma_plus_rad, sigma_minus_rad, eps_rad, x_star, y_star):
    """Main-beam solid angle on the sphere of the elliptical Gaussian of Eq. 1 (sr).

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad, eps_rad, x_star, y_star : float or array_like
        As in :func:`gaussian_sphere_factor`.

    Returns
    -------
    numpy.ndarray
        2 pi sigma_+ sigma_- <1/z>.
    """
    plane = 2.0 * np.pi * np.asarray(sigma_plus_rad) * np.asarray(sigma_minus_rad)
    return plane * gaussian_sphere_factor(sigma_plus_rad, sigma_minus_rad, eps_rad, x_star, y_star)


def sphere_solid_angle_sr(response, x0: float, y0: float, half_width: float, n: int = 401):
    """Integral of a response over the sphere around (x0, y0), numerically.

    Gauss-Legendre quadrature of J(x, y) / z over the square |x - x0|, |y - y0| <=
    ``half_width`` (direction cosines); the beam must have fallen to nothing at its edge.

    Parameters
    ----------
    response : callable
        ``response(x, y)`` on arrays of direction cosines.
    x0, y0 : float
        Centre of the integration square.
    half_width : float
        Half side of the square (direction cosines), inside the unit disc.
    n : int
        Quadrature nodes per axis.

    Returns
    -------
    tuple of float
        (Omega on the sphere, Omega in the plane), in sr.
    """
    nodes, weights = np.polynomial.legendre.leggauss(n)
    xs = x0 + half_width * nodes
    ys = y0 + half_width * nodes
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    w = np.outer(weights, weights) * half_width**2
    j = np.asarray(response(xx, yy), float)
    z = np.sqrt(1.0 - xx**2 - yy**2)
    return float(np.sum(w * j / z)), float(np.sum(w * j))


def main_beam_solid_angle_sr(beam) -> tuple[float, float]:
    """Solid angle of a simulator beam on the sphere and in the plane (sr).

    Parameters
    ----------
    beam : GaussianBeam or GridBeam
        A Gaussian beam (Eq. 1: the closed form :func:`gaussian_sphere_solid_angle_sr`)
        or a tabulated grid beam (its own sum of power / z, ``GridBeam.omega_sky_sr``).

    Returns
    -------
    tuple of float
        (Omega on the sphere, Omega in the plane); the plane one is the paper's
        2 pi sigma_+ sigma_- (the grid's sum of power for a grid beam).
    """
    if hasattr(beam, "omega_sky_sr"):
        return float(beam.omega_sky_sr()), float(beam.omega_main_sr)
    sphere = gaussian_sphere_solid_angle_sr(
        beam.sigma_plus_rad,
        beam.sigma_minus_rad,
        np.radians(beam.eps_deg),
        beam.x_star,
        beam.y_star,
    )
    return float(sphere), float(beam.omega_main_sr)
