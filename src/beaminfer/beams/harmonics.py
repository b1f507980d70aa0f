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


def elliptical_gaussian_blm(
    sigma_plus_rad, sigma_minus_rad, psi_rad, lmax: int, mmax: int
) -> np.ndarray:
    """b_lm of elliptical Gaussians in the small-angle closed form (Planck LevelS's).

    With the beam at the pole and its major axis (sigma_+) at angle psi from x_B towards
    y_B (the beam frame of :func:`beam_frame_basis`),

        b_lm = sqrt((2l + 1) / (4 pi)) exp(-l(l+1) sigma_-^2 / 2)
               ive(m/2, l(l+1) (sigma_+^2 - sigma_-^2) / 4) exp(-i m psi)

    for even m, 0 for odd m (``ive`` the scaled modified Bessel function); m = 0 is the
    window of :func:`beaminfer.products.window.compute.gaussian_window` times
    sqrt((2l + 1) / (4 pi)), and the intensity part of litebird_sim's
    ``gauss_beam_to_alm(fwhm_rad, ellipticity=sigma_+/sigma_-, psi_ell_rad=psi)``. The
    exact transform of the direction-cosine Gaussian (:func:`gaussian_blm`) differs by
    the small-angle terms, 2.4e-5 in B_l at most for sigma = 20'.

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad, psi_rad : float or array_like, shape (n,)
        Principal dispersions on the sky (rad, sigma_+ >= sigma_-) and major-axis angle.
    lmax, mmax : int
        Band limit and largest m kept (0 <= mmax <= lmax).

    Returns
    -------
    numpy.ndarray
        complex128, healpy ordering for (lmax, mmax): shape (nalm,) for scalars, else
        (n, nalm); b_00 = 1 / sqrt(4 pi) (unit integral).
    """
    from scipy.special import ive

    lmax, mmax = int(lmax), int(mmax)
    if lmax < 0 or not 0 <= mmax <= lmax:
        raise BeamInferError(f"need 0 <= mmax <= lmax, got lmax={lmax}, mmax={mmax}")
    sp = np.asarray(sigma_plus_rad, dtype=np.float64)
    sm = np.asarray(sigma_minus_rad, dtype=np.float64)
    psi = np.asarray(psi_rad, dtype=np.float64)
    scalar = sp.ndim == 0 and sm.ndim == 0 and psi.ndim == 0
    sp, sm, psi = (np.atleast_1d(a) for a in np.broadcast_arrays(sp, sm, psi))
    if not (np.all(sm > 0) and np.all(sp >= sm) and np.all(np.isfinite(psi))):
        raise BeamInferError("need sigma_+ >= sigma_- > 0 and a finite psi")
    ell = np.arange(lmax + 1, dtype=np.float64)
    ll = ell * (ell + 1.0)
    norm = np.sqrt((2.0 * ell + 1.0) / (4.0 * np.pi))
    base = norm[None, :] * np.exp(-0.5 * ll[None, :] * sm[:, None] ** 2)
    z = 0.25 * ll[None, :] * (sp[:, None] ** 2 - sm[:, None] ** 2)
    out = np.zeros((sp.size, (mmax + 1) * (2 * lmax + 2 - mmax) // 2), dtype=np.complex128)
    for m in range(0, mmax + 1, 2):
        start = m * (2 * lmax + 1 - m) // 2
        phase = np.exp(-1j * m * psi)[:, None]
        out[:, start + m : start + lmax + 1] = (base * ive(m // 2, z))[:, m:] * phase
    return out[0] if scalar else out


def gaussian_mmax(sigma_plus_rad, sigma_minus_rad, lmax: int, tol: float = 1e-6) -> int:
    """The m that :func:`elliptical_gaussian_blm` needs: every |b_lm| beyond it below ``tol``.

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad : float or array_like
        Principal dispersions (rad); the most elliptical of them decides.
    lmax : int
        Band limit.
    tol : float
        Largest |b_lm| (m > mmax, any l <= lmax) relative to the largest |b_l0| left out.

    Returns
    -------
    int
        0 for circular beams, else an even m <= lmax.
    """
    from scipy.special import ive

    sp = np.atleast_1d(np.asarray(sigma_plus_rad, dtype=np.float64))
    sm = np.atleast_1d(np.asarray(sigma_minus_rad, dtype=np.float64))
    k = int(np.argmax(sp**2 - sm**2))
    if not sp[k] > sm[k]:
        return 0
    ell = np.arange(int(lmax) + 1, dtype=np.float64)
    ll = ell * (ell + 1.0)
    base = np.sqrt((2.0 * ell + 1.0) / (4.0 * np.pi)) * np.exp(-0.5 * ll * sm[k] ** 2)
    z = 0.25 * ll * (sp[k] ** 2 - sm[k] ** 2)
    top = float(np.max(base * ive(0, z)))
    m = 0
    while m + 2 <= lmax and np.max((base * ive((m + 2) // 2, z))[m + 2 :]) > tol * top:
        m += 2
    return m
