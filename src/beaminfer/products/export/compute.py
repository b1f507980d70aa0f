"""The exported beam's numbers: b_lm of the draws and of their mean, maps, the beam record.

Every draw of an Eq. 1 posterior (elliptical or circular) is put at the pole of the beam
frame (:func:`beaminfer.beams.harmonics.beam_frame_basis` about the posterior-mean
centroid, so psi = 0 is the projection of x_T), projected to the sky as the window does
(:func:`beaminfer.products.window.compute.sky_ellipse`), and transformed in the closed
form of :func:`beaminfer.beams.harmonics.elliptical_gaussian_blm`: its m = 0 part is the
draw's B_l of ``window.fits`` exactly. The posterior-mean beam is the mean of the draws'
unit-integral beams, so its b_lm is the mean of theirs and its B_l the mean of their B_l
(``window.fits``' TEMPERATURE is their median). The centroid's spread is not in the beam:
it is the pointing's, reported in the record.

A Gauss-Hermite (``hermite<n>``, ``hermite<n>w``) draw is put at the pole with its
*centroid* there (the point ``window.fits`` symmetrises it about,
:mod:`beaminfer.products.window.hermite`), and transformed in the same flat-sky
approximation as its window: the azimuthal harmonics of the beam on a polar grid about
the centroid, Hankel-transformed with J_m
(:func:`beaminfer.products.window.hermite.harmonic_transform`), so its m = 0 part is its
``window.fits`` B_l and, with every coefficient zero, the b_lm are the Gaussian closed form.
Its FWHM, ellipticity and psi in the record are the Gaussian part's (the best-fitting
Gaussian: the series starts at order 3); the solid angle and centroid are the full beam's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beaminfer.beams import wings
from beaminfer.beams.harmonics import (
    elliptical_gaussian,
    elliptical_gaussian_blm,
    gaussian_mmax,
    offaxis_beam_function,
)
from beaminfer.beams.shapelets import sphere_solid_angle_sr
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.products.window import hermite
from beaminfer.products.window.compute import shape_coordinates, sky_ellipse

#: FWHM / sigma of a Gaussian.
FWHM_PER_SIGMA = math.sqrt(8.0 * math.log(2.0))
#: Largest |b_lm| left out above mmax, relative to the largest |b_l0| (default mmax).
MMAX_TOL = 1e-6
#: Radius of the beam maps, in sigma_+ of the widest draw (exp(-18) of the peak there).
MAP_RADIUS_SIGMA = 6.0
#: Chunk of draws transformed at once (memory: chunk x nalm complex numbers).
CHUNK = 64
#: Draws the posterior-mean b_lm is averaged over by default (evenly thinned; its Monte
#: Carlo standard error is reported; 4000 draws to lmax 3000 cost 30 CPU s).
MEAN_DRAWS = 1000


class ExportError(BeamInferError):
    """The beam cannot be exported as asked."""


@dataclass(frozen=True)
class SkyBeams:
    """The draws' Gaussian beams on the sky, in the beam frame about the mean centroid.

    Attributes
    ----------
    sigma_plus, sigma_minus : numpy.ndarray, shape (n,)
        Principal dispersions on the sky (rad).
    psi : numpy.ndarray, shape (n,)
        Major axis from x_B towards y_B (rad, within pi/2 of the draws' axial mean).
    x0, y0 : float
        The posterior-mean centroid (telescope direction cosines), the beam frame's pole.
    offsets : numpy.ndarray, shape (n, 2)
        Each draw's centroid minus its Gaussian part's centre (direction cosines): zero
        for Eq. 1, the Gauss-Hermite series' first moment otherwise.
    order : int
        The Gauss-Hermite order (0: Eq. 1).
    hermite : dict
        For ``order`` > 0, the arguments of
        :func:`beaminfer.products.window.hermite.polar_grid`: ``sigma_arcmin``, ``g1``,
        ``g2``, ``coeffs`` and the projection centre ``x_star``, ``y_star`` (the draws'
        mean Gaussian centre, as the window's); empty otherwise.
    """

    sigma_plus: np.ndarray
    sigma_minus: np.ndarray
    psi: np.ndarray
    x0: float
    y0: float
    offsets: np.ndarray | None = None
    order: int = 0
    hermite: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of draws."""
        return int(self.sigma_plus.size)


def _axial(psi: np.ndarray) -> np.ndarray:
    """Axial angles (mod pi) unwrapped to within pi/2 of their axial mean."""
    centre = 0.5 * math.atan2(float(np.mean(np.sin(2 * psi))), float(np.mean(np.cos(2 * psi))))
    return centre + (psi - centre + 0.5 * np.pi) % np.pi - 0.5 * np.pi


def sky_beams(draws) -> SkyBeams:
    """The draws of a posterior as sky beams in the beam frame about the mean centroid.

    Parameters
    ----------
    draws : beaminfer.products.window.read.WindowDraws
        The pooled draws: an Eq. 1 model (``order`` 0) or a Gauss-Hermite one.

    Returns
    -------
    SkyBeams
        The Gaussian (part's) sky ellipses; for Gauss-Hermite draws also their centroid
        offsets and what their harmonic transform needs.
    """
    xs, ys = float(np.mean(draws.x_star)), float(np.mean(draws.y_star))
    sp, sm, psi = sky_ellipse(draws.sigma_arcmin, draws.r, draws.eps_deg, xs, ys)
    sp, sm, psi = (np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (sp, sm, psi))
    order = int(getattr(draws, "order", 0) or 0)
    offsets = np.zeros((sp.size, 2))
    extra = {}
    if order:
        g1, g2 = shape_coordinates(draws.r, draws.eps_deg)
        offsets = hermite.centroid_offsets(draws.sigma_arcmin, g1, g2, draws.coeffs, order)
        extra = {
            "sigma_arcmin": np.asarray(draws.sigma_arcmin, dtype=np.float64),
            "g1": g1,
            "g2": g2,
            "coeffs": {k: np.asarray(v, dtype=np.float64) for k, v in draws.coeffs.items()},
            "x_star": xs,
            "y_star": ys,
        }
    x0 = xs + float(np.mean(offsets[:, 0]))
    y0 = ys + float(np.mean(offsets[:, 1]))
    return SkyBeams(sp, np.minimum(sm, sp), _axial(psi), x0, y0, offsets, order, extra)


def _hermite_grid(beams: SkyBeams, index, lmax: int, mmax: int):
    """The polar grid of the Gauss-Hermite draws ``index`` (enough azimuths for mmax)."""
    h = beams.hermite
    i = np.asarray(index, dtype=np.int64)
    g1, g2 = h["g1"], h["g2"]
    ratio = float(np.max(beams.sigma_plus / beams.sigma_minus))
    n_phi = max(
        hermite.azimuths_needed(ratio, beams.order),
        16 * math.ceil((2 * mmax + 2 * hermite.ALIAS_MARGIN) / 16),
    )
    return hermite.polar_grid(
        h["sigma_arcmin"][i],
        g1[i],
        g2[i],
        {k: v[i] for k, v in h["coeffs"].items()},
        beams.order,
        lmax,
        x_star=h["x_star"],
        y_star=h["y_star"],
        n_phi=n_phi,
    )


def _hermite_profiles(beams: SkyBeams, index, lmax: int, mmax: int):
    """(grid, normalised harmonic profiles (k, mmax + 1, n_rho)) of the draws ``index``.

    One grid for all of them (its radius reaches the widest), so that profiles can be
    averaged before the (linear) transform.
    """
    grid = _hermite_grid(beams, index, lmax, mmax)
    prof = [
        hermite.harmonic_profiles(grid, slice(lo, min(lo + CHUNK, grid.n)), mmax)
        for lo in range(0, grid.n, CHUNK)
    ]
    return grid, np.concatenate(prof, axis=0)


def choose_mmax(beams: SkyBeams, lmax: int, mmax: int | None = None) -> int:
    """The m the b_lm keep: the given one, else :func:`gaussian_mmax` at :data:`MMAX_TOL`.

    Parameters
    ----------
    beams : SkyBeams
        The draws.
    lmax : int
        Band limit.
    mmax : int, optional
        Asked for (0 ... lmax).

    Returns
    -------
    int
    """
    if mmax is None and beams.order:
        return hermite_mmax(beams, lmax)
    if mmax is None:
        return gaussian_mmax(beams.sigma_plus, beams.sigma_minus, lmax, MMAX_TOL)
    if isinstance(mmax, bool) or not isinstance(mmax, int | np.integer) or not 0 <= mmax <= lmax:
        raise ExportError(f"mmax must be an integer in 0 ... lmax = {lmax}, got {mmax!r}")
    return int(mmax)


#: Draws (evenly thinned) whose b_lm, with the mean's, set a Gauss-Hermite beam's mmax.
MMAX_DRAWS = 64


def hermite_mmax(beams: SkyBeams, lmax: int, tol: float = MMAX_TOL) -> int:
    """The m a Gauss-Hermite export keeps: every |b_lm| beyond it below ``tol`` max |b_l0|.

    Taken over the posterior-mean beam and :data:`MMAX_DRAWS` evenly thinned draws, with
    b_lm computed up to the grid's alias-free order (n_phi / 2 - ALIAS_MARGIN).

    Parameters
    ----------
    beams : SkyBeams
        Gauss-Hermite draws.
    lmax : int
        Band limit.
    tol : float
        Relative threshold.

    Returns
    -------
    int
    """
    ratio = float(np.max(beams.sigma_plus / beams.sigma_minus))
    cap = min(
        int(lmax),
        hermite.azimuths_needed(ratio, beams.order) // 2 - hermite.ALIAS_MARGIN,
    )
    index = mean_index(beams.n, MMAX_DRAWS)
    grid, prof = _hermite_profiles(beams, index, lmax, cap)
    blm = hermite.harmonic_transform(
        np.concatenate([prof, prof.mean(axis=0, keepdims=True)]), grid.rho, lmax
    )
    top = np.max(np.abs(blm[:, : lmax + 1]))
    mmax = 0
    for m in range(1, cap + 1):
        start = m * (2 * lmax + 1 - m) // 2 + m
        if np.max(np.abs(blm[:, start : start + lmax + 1 - m])) > tol * top:
            mmax = m
    return mmax


def draw_blms(beams: SkyBeams, index, lmax: int, mmax: int) -> np.ndarray:
    """b_lm of the draws ``index``.

    Parameters
    ----------
    beams : SkyBeams
        The draws.
    index : array_like of int
        Which draws.
    lmax, mmax : int
        Band limit and largest m.

    Returns
    -------
    numpy.ndarray
        complex128, shape (len(index), nalm), healpy ordering.
    """
    i = np.asarray(index, dtype=np.int64)
    if beams.order:
        grid, prof = _hermite_profiles(beams, i, lmax, mmax)
        return hermite.harmonic_transform(prof, grid.rho, lmax)
    return elliptical_gaussian_blm(
        beams.sigma_plus[i], beams.sigma_minus[i], beams.psi[i], lmax, mmax
    ).reshape(i.size, -1)


def mean_index(n: int, max_draws: int | None = None) -> np.ndarray:
    """The draws the mean b_lm is taken over: all, or ``max_draws`` evenly thinned.

    Parameters
    ----------
    n : int
        Pooled draws.
    max_draws : int, optional
        At most this many (None: all).

    Returns
    -------
    numpy.ndarray of int
    """
    if max_draws is not None and (
        isinstance(max_draws, bool) or not isinstance(max_draws, int) or max_draws < 1
    ):
        raise ExportError(f"the draws of the mean must be an integer >= 1, got {max_draws!r}")
    if max_draws is None or max_draws >= n:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, int(max_draws)).round().astype(np.int64))


def mean_blm(beams: SkyBeams, lmax: int, mmax: int, index=None) -> tuple[np.ndarray, np.ndarray]:
    """b_lm of the posterior-mean beam: the mean of the draws' b_lm, and its MC error.

    Parameters
    ----------
    beams : SkyBeams
        The draws.
    lmax, mmax : int
        Band limit and largest m.
    index : array_like of int, optional
        The draws averaged (default all; :func:`mean_index` thins them).

    Returns
    -------
    tuple of numpy.ndarray
        The mean b_lm (complex128, shape (nalm,)) and the standard error of its B_l
        (m = 0 part), sd over the draws averaged / sqrt(their number), shape (lmax + 1,).
    """
    index = np.arange(beams.n) if index is None else np.asarray(index, dtype=np.int64)
    if beams.order:
        return _hermite_mean_blm(beams, lmax, mmax, index)
    total = None
    sq = np.zeros(lmax + 1)
    for start in range(0, index.size, CHUNK):
        part = draw_blms(beams, index[start : start + CHUNK], lmax, mmax)
        total = part.sum(axis=0) if total is None else total + part.sum(axis=0)
        sq += np.sum(part[:, : lmax + 1].real ** 2, axis=0)
    n = index.size
    mean = total / n
    ell = np.arange(lmax + 1)
    var = np.maximum(sq / n - mean[: lmax + 1].real ** 2, 0.0) * n / max(n - 1, 1)
    se = np.sqrt(var / n) * np.sqrt(4.0 * np.pi / (2 * ell + 1))
    return mean, se


def _hermite_mean_blm(beams: SkyBeams, lmax: int, mmax: int, index):
    """:func:`mean_blm` of Gauss-Hermite draws: the transform of their mean profile."""
    from scipy.special import j0

    grid, prof = _hermite_profiles(beams, index, lmax, mmax)
    mean = hermite.harmonic_transform(prof.mean(axis=0, keepdims=True), grid.rho, lmax)[0]
    ell = np.arange(lmax + 1, dtype=np.float64)
    bl = prof[:, 0, :].real @ j0(np.sqrt(ell * (ell + 1.0))[None, :] * grid.rho[:, None])
    n = index.size
    se = np.std(bl, axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(lmax + 1)
    return mean, se


def map_radius(beams: SkyBeams) -> float:
    """Radius (rad) of the beam maps: :data:`MAP_RADIUS_SIGMA` sigma_+ of the widest draw."""
    return MAP_RADIUS_SIGMA * float(np.max(beams.sigma_plus))


def default_nside(beams: SkyBeams) -> int:
    """The smallest power-of-2 nside whose pixels are at most FWHM / 10 of the mean beam."""
    fwhm = FWHM_PER_SIGMA * float(np.sqrt(np.mean(beams.sigma_plus * beams.sigma_minus)))
    nside = 1
    while math.sqrt(4 * math.pi / (12 * nside * nside)) > fwhm / 10 and nside < 2**20:
        nside *= 2
    return nside


def _draw_response(draws, beams: SkyBeams, k: int):
    """Draw k's response in direction-cosine offsets from its centroid (peak-1 Gaussian part)."""
    dx, dy = (float(v) for v in beams.offsets[k])
    if not beams.order:
        resp = elliptical_gaussian(draws.sigma_arcmin[k], draws.r[k], draws.eps_deg[k])
        return lambda du, dv: resp(du + dx, dv + dy)
    h = beams.hermite
    a = hermite.whitening_matrices(
        h["sigma_arcmin"][k : k + 1] * RAD_PER_ARCMIN, h["g1"][k : k + 1], h["g2"][k : k + 1]
    )[0]
    amat = hermite.coefficient_square(
        hermite.coefficient_matrix(
            {n: v[k : k + 1] for n, v in h["coeffs"].items()}, beams.order, 1
        ),
        beams.order,
    )
    wing = {n: float(h["coeffs"][n][k]) for n in wings.names_in(h["coeffs"])}

    def resp(du, dv):
        u1, u2 = np.asarray(du) + dx, np.asarray(dv) + dy
        w1, w2 = a[0, 0] * u1 + a[0, 1] * u2, a[1, 0] * u1 + a[1, 1] * u2
        j = hermite.whitened_beam(w1[None], w2[None], amat, beams.order)[0]
        return j + wings.profile(w1, w2, wing, np) if wing else j

    return resp


def _solid_angles(draws, beams: SkyBeams, x_star, y_star):
    """(sphere, plane) solid angles of every draw's response, centred at (x_star, y_star)."""
    g1, g2 = shape_coordinates(draws.r, draws.eps_deg)
    coeffs = beams.hermite.get("coeffs", {})
    return sphere_solid_angle_sr(
        draws.sigma_arcmin * RAD_PER_ARCMIN, g1, g2, x_star, y_star, coeffs, beams.order
    )


def beam_model_on_sphere(draws, beams: SkyBeams, theta, phi) -> np.ndarray:
    """The posterior-mean beam (unit integral, sr^-1) at beam-frame directions, exactly.

    Each draw's response (Eq. 1 or Gauss-Hermite, in direction cosines, its centroid at
    the mean centroid) is mapped onto the sphere exactly
    (:func:`beaminfer.beams.harmonics.offaxis_beam_function`) and divided by its sphere
    solid angle (:func:`beaminfer.beams.shapelets.sphere_solid_angle_sr`).

    Parameters
    ----------
    draws : WindowDraws
        The pooled draws.
    beams : SkyBeams
        Their sky beams (the centroid).
    theta, phi : numpy.ndarray
        Beam-frame colatitude and azimuth (rad).

    Returns
    -------
    numpy.ndarray
        The mean over draws, shape of ``theta``.
    """
    omega, _ = _solid_angles(
        draws, beams, beams.x0 - beams.offsets[:, 0], beams.y0 - beams.offsets[:, 1]
    )
    total = np.zeros(np.shape(theta))
    for k in range(draws.n_draws):
        resp = _draw_response(draws, beams, k)
        total += offaxis_beam_function(resp, beams.x0, beams.y0)(theta, phi) / omega[k]
    return total / draws.n_draws


def beam_model_on_plane(draws, beams: SkyBeams, du, dv) -> np.ndarray:
    """The posterior-mean beam in direction-cosine offsets from the mean centroid.

    Parameters
    ----------
    draws : WindowDraws
        The pooled draws.
    beams : SkyBeams
        Their sky beams (the centroid).
    du, dv : numpy.ndarray
        Offsets x_T - x0, y_T - y0.

    Returns
    -------
    numpy.ndarray
        The mean of the draws' responses (each centroid at the offsets' origin) over their
        plane integrals (sr^-1).
    """
    _, plane = _solid_angles(draws, beams, beams.x0, beams.y0)
    total = np.zeros(np.shape(du))
    for k in range(draws.n_draws):
        total += _draw_response(draws, beams, k)(du, dv) / plane[k]
    return total / draws.n_draws


def _stats(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    q = np.quantile(x, [0.025, 0.16, 0.5, 0.84, 0.975])
    return {
        "mean": float(np.mean(x)),
        "sd": float(np.std(x, ddof=1)) if x.size > 1 else 0.0,
        "median": float(q[2]),
        "ci68": [float(q[1]), float(q[3])],
        "ci95": [float(q[0]), float(q[4])],
    }


def beam_record(draws, beams: SkyBeams) -> dict:
    """The instrument-database parameters of the beam, each with its posterior statistics.

    Parameters
    ----------
    draws : WindowDraws
        The pooled draws.
    beams : SkyBeams
        Their sky beams.

    Returns
    -------
    dict
        ``parameters``: name -> {``mean``, ``sd``, ``median``, ``ci68``, ``ci95``,
        ``unit``, ``definition``}; the FWHM (geometric mean of the sky axes, and each
        axis), the ellipticity (litebird_sim's and Planck's: FWHM_max / FWHM_min on the
        sky), beaminfer's r and eps_deg (as fitted, direction cosines), litebird_sim's
        psi_rad (major axis in the beam frame), the sphere solid angle and the centroid.
    """
    sp, sm = beams.sigma_plus, beams.sigma_minus
    omega, _ = _solid_angles(draws, beams, draws.x_star, draws.y_star)
    x_c, y_c = draws.x_star + beams.offsets[:, 0], draws.y_star + beams.offsets[:, 1]
    part = " of the Gaussian part" if beams.order else ""
    arcmin = FWHM_PER_SIGMA / RAD_PER_ARCMIN
    eps = _axial(np.deg2rad(draws.eps_deg))
    table = {
        "fwhm_arcmin": (
            arcmin * np.sqrt(sp * sm),
            "arcmin",
            "sqrt(8 ln 2) sqrt(sigma_+ sigma_-) on the sky (litebird_sim fwhm_arcmin; RIMO FWHM)"
            + part,
        ),
        "fwhm_major_arcmin": (arcmin * sp, "arcmin", "sqrt(8 ln 2) sigma_+ on the sky" + part),
        "fwhm_minor_arcmin": (arcmin * sm, "arcmin", "sqrt(8 ln 2) sigma_- on the sky" + part),
        "ellipticity": (
            sp / sm,
            "1",
            "FWHM_max / FWHM_min on the sky, >= 1 (litebird_sim ellipticity; RIMO ellipticity)"
            + part,
        ),
        "r": (draws.r, "1", "beaminfer's r = sigma_+ / sigma_- in direction cosines (Eq. 1)"),
        "eps_deg": (
            np.rad2deg(eps),
            "deg",
            "beaminfer's psi: major axis from x_T towards y_T in direction cosines (Eq. 1)",
        ),
        "psi_rad": (
            beams.psi,
            "rad",
            "litebird_sim psi_rad / psi_ell_rad: major axis on the sky from x_B towards y_B "
            "of the beam frame (x_B: x_T projected at the beam axis); RIMO psi_ell likewise" + part,
        ),
        "solid_angle_sr": (
            omega,
            "sr",
            "integral over the sphere of the model's response, Gaussian part's peak 1 "
            "(exact projection)",
        ),
        "x_star": (x_c, "1", "beam centroid, telescope direction cosine x_T"),
        "y_star": (y_c, "1", "beam centroid, telescope direction cosine y_T"),
    }
    params = {}
    for name, (values, unit, definition) in table.items():
        params[name] = {**_stats(values), "unit": unit, "definition": definition}
    return {"n_draws": int(draws.n_draws), "parameters": params}
