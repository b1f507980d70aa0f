"""Spherical-harmonic coefficients b_lm of (asymmetric) beams, as ducc0.totalconvolve wants them.

Frames
------
A beam is described in its *beam frame*: z_B on the beam axis, x_B and y_B
spanning the tangent plane there; (theta, phi) are the colatitude from z_B and
the azimuth from x_B towards y_B. For a beam sitting off axis at telescope
direction cosines (x0, y0) (``docs/conventions``: x = g.x_T, y = g.y_T), the
beam frame is

    z_B = (x0, y0, sqrt(1 - x0^2 - y0^2))  in (x_T, y_T, z_T) components,
    x_B = unit(x_T - (x_T.z_B) z_B),       y_B = z_B cross x_B,

so for x0 = y0 = 0 the beam frame is the telescope frame. A response given as
a function of direction-cosine offsets ``response(dx, dy)`` with
dx = g.x_T - x0, dy = g.y_T - y0 (paper Eq. 1 is of this kind) is evaluated
exactly at every beam-frame direction: the projection of the off-axis beam
onto the sky is kept, not linearised.

Normalisation
-------------
b_lm = integral B(n) Y_lm^*(n) dOmega with B normalised to unit integral, so
b_00 = 1 / sqrt(4 pi) and a unit monopole sky convolves to 1. For a circular
beam b_l0 = sqrt((2l + 1) / (4 pi)) B_l with B_l the usual window function.
"""

from __future__ import annotations

from collections.abc import Callable

import ducc0
import numpy as np

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.instrument.beams import gaussian_response, sigma_pm_rad

#: A beam response as a function of beam-frame colatitude and azimuth (radians).
BeamFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: A beam response as a function of direction-cosine offsets from the beam centre.
OffsetResponse = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise BeamInferError(f"{name} must be a positive finite number, got {value!r}")
    return value


def elliptical_gaussian(sigma_arcmin: float, r: float, eps_deg: float) -> OffsetResponse:
    """Paper Eq. 1 as a function of direction-cosine offsets (peak 1, not normalised).

    J(u) = exp(-1/2 (R u)^T diag(sigma_+^-2, sigma_-^-2) (R u)), sigma_+ = sigma sqrt(r),
    sigma_- = sigma / sqrt(r), major axis at ``eps_deg`` from x_T towards y_T.
    """
    sigma_arcmin = _check_positive("sigma_arcmin", sigma_arcmin)
    r = _check_positive("r", r)
    if r < 1.0:
        raise BeamInferError(f"axis ratio r = sigma_+/sigma_- must be >= 1, got {r}")
    eps = np.deg2rad(float(eps_deg))
    if not np.isfinite(eps):
        raise BeamInferError(f"eps_deg must be finite, got {eps_deg!r}")
    sp, sm = sigma_pm_rad(sigma_arcmin, r)

    def response(dx, dy):
        return gaussian_response(dx, dy, 0.0, 0.0, sp, sm, eps)

    return response


def circular_gaussian(sigma_arcmin: float) -> OffsetResponse:
    """Circular Gaussian exp(-(dx^2 + dy^2) / (2 sigma^2)) in direction-cosine offsets."""
    return elliptical_gaussian(sigma_arcmin, 1.0, 0.0)


def beam_frame_basis(x0: float = 0.0, y0: float = 0.0) -> np.ndarray:
    """Rows x_B, y_B, z_B of the beam frame of a beam centred at (x0, y0), in telescope axes."""
    x0, y0 = float(x0), float(y0)
    rho2 = x0 * x0 + y0 * y0
    if not np.isfinite(rho2) or rho2 >= 1.0:
        raise BeamInferError(f"beam centre (x0, y0) = ({x0}, {y0}) is not a direction")
    z_b = np.array([x0, y0, np.sqrt(1.0 - rho2)])
    x_b = np.array([1.0, 0.0, 0.0]) - x0 * z_b
    x_b /= np.linalg.norm(x_b)
    y_b = np.cross(z_b, x_b)
    return np.vstack([x_b, y_b, z_b])


def offaxis_beam_function(response: OffsetResponse, x0: float = 0.0, y0: float = 0.0):
    """Turn ``response(dx, dy)`` of a beam centred at (x0, y0) into a beam-frame function.

    The returned ``f(theta, phi)`` maps the beam-frame direction to telescope
    direction cosines (x, y), returns ``response(x - x0, y - y0)``, and zero
    behind the telescope (g.z_T <= 0).
    """
    basis = beam_frame_basis(x0, y0)

    def beam(theta, phi):
        st = np.sin(theta)
        vb = np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)
        vt = vb @ basis  # components along x_T, y_T, z_T
        val = np.asarray(response(vt[..., 0] - basis[2, 0], vt[..., 1] - basis[2, 1]))
        return np.where(vt[..., 2] > 0.0, val, 0.0)

    return beam


def blm_from_function(
    beam: BeamFunction,
    lmax: int,
    mmax: int,
    *,
    theta_max_rad: float,
    oversample: int = 2,
    nphi: int | None = None,
    nthreads: int = 1,
) -> np.ndarray:
    """b_lm of a beam given in its beam frame, normalised to unit integral.

    The beam is sampled on a Gauss-Legendre grid (``oversample * (lmax + 1)``
    rings, ``nphi`` points per ring) around the beam axis, set to zero beyond
    ``theta_max_rad``, and transformed with ``ducc0.sht.experimental.analysis_2d``.

    Parameters
    ----------
    beam : callable
        ``beam(theta_rad, phi_rad)`` on arrays, real, in the beam frame.
    lmax, mmax : int
        Band limit and largest azimuthal order kept (``kmax`` of totalconvolve).
    theta_max_rad : float
        Radius of the beam's support (the response is taken as zero outside).
    oversample : int
        Rings per (lmax + 1): 1 is exact for a beam band-limited to lmax + 1,
        2 leaves margin for beams with power beyond lmax.
    nphi : int, optional
        Points per ring; default max(64, 8 (mmax + 1)), so that azimuthal
        structure above mmax does not alias into the kept orders.
    nthreads : int
        Threads for the transform.

    Returns
    -------
    numpy.ndarray
        complex128 b_lm, healpy ordering for (lmax, mmax), b_00 = 1 / sqrt(4 pi).
    """
    lmax, mmax = int(lmax), int(mmax)
    if lmax < 0 or not 0 <= mmax <= lmax:
        raise BeamInferError(f"need 0 <= mmax <= lmax, got lmax={lmax}, mmax={mmax}")
    theta_max = _check_positive("theta_max_rad", theta_max_rad)
    if int(oversample) < 1:
        raise BeamInferError(f"oversample must be >= 1, got {oversample}")
    ntheta = int(oversample) * (lmax + 1)
    if nphi is None:
        nphi = max(64, 8 * (mmax + 1))
    nphi = int(nphi)
    if nphi < 2 * mmax + 1:
        raise BeamInferError(f"nphi = {nphi} cannot resolve mmax = {mmax} (need >= 2 mmax + 1)")
    thetas = ducc0.misc.GL_thetas(ntheta)
    phis = 2.0 * np.pi * np.arange(nphi) / nphi
    inside = thetas <= theta_max
    grid = np.zeros((1, ntheta, nphi))
    if np.any(inside):
        th, ph = np.meshgrid(thetas[inside], phis, indexing="ij")
        values = np.asarray(beam(th, ph), dtype=np.float64)
        if values.shape != th.shape or not np.all(np.isfinite(values)):
            raise BeamInferError("the beam function must return finite values of its input shape")
        grid[0, inside] = values
    # analysis_2d inverts synthesis; for a GL grid with enough rings it is the quadrature
    # b_lm = sum_i w_i B(n_i) Y_lm^*(n_i).
    blm = ducc0.sht.experimental.analysis_2d(
        map=grid, spin=0, lmax=lmax, mmax=mmax, geometry="GL", nthreads=int(nthreads)
    )[0]
    b00 = blm[0].real
    if not b00 > 0.0:
        raise BeamInferError("the beam has no positive integral inside theta_max_rad")
    return blm * (1.0 / (np.sqrt(4.0 * np.pi) * b00))


def blm_from_offsets(
    response: OffsetResponse,
    lmax: int,
    mmax: int,
    *,
    x0: float = 0.0,
    y0: float = 0.0,
    theta_max_rad: float,
    **kwargs,
) -> np.ndarray:
    """b_lm of a beam ``response(dx, dy)`` centred at telescope direction cosines (x0, y0).

    See :func:`offaxis_beam_function` and :func:`blm_from_function` (which
    takes the remaining keyword arguments).
    """
    beam = offaxis_beam_function(response, x0, y0)
    return blm_from_function(beam, lmax, mmax, theta_max_rad=theta_max_rad, **kwargs)


def gaussian_blm(
    sigma_arcmin: float,
    lmax: int,
    mmax: int,
    *,
    r: float = 1.0,
    eps_deg: float = 0.0,
    x0: float = 0.0,
    y0: float = 0.0,
    n_sigma: float = 8.0,
    **kwargs,
) -> np.ndarray:
    """b_lm of the paper's elliptical (or, r = 1, circular) Gaussian centred at (x0, y0).

    The support is cut at ``n_sigma`` sigma_+ (exp(-32) of the peak for 8).
    """
    response = elliptical_gaussian(sigma_arcmin, r, eps_deg)
    theta_max = float(n_sigma) * float(sigma_arcmin) * np.sqrt(float(r)) * RAD_PER_ARCMIN
    return blm_from_offsets(response, lmax, mmax, x0=x0, y0=y0, theta_max_rad=theta_max, **kwargs)
