"""The window function B_l of a beam and its credible bands over posterior draws.

Definition
----------
B_l is the window of the *azimuthally symmetrised* beam: the beam averaged over
its orientation about its axis, whose Legendre transform, normalised to B_0 = 1,
is B_l = b_l0 sqrt(4 pi / (2 l + 1)) / (sqrt(4 pi) b_00) with b_lm the beam's
spherical-harmonic coefficients in its own frame. A survey that sees every sky
pixel at many orientations (a spinning satellite's rings crossing at many angles)
smooths the sky with that averaged beam, so B_l^2 is the factor the measured C_l
carries. It is the m = 0 part of b_lm, not the rms over m,
sqrt(sum_m |b_lm|^2 / (2 l + 1)), which is the power of a map made with one fixed
orientation (see docs/window.md).

Elliptical Gaussian
-------------------
For paper Eq. 1 with dispersions sigma_+ and sigma_- in the tangent plane of the
sky at the beam centre, the flat-sky (small-angle) harmonic transform averaged over
the azimuth of the wave vector is exactly

    B_l = exp(-L (s+^2 + s-^2) / 4) I0(L (s+^2 - s-^2) / 4),   L = l (l + 1),

evaluated as ``ive(0, x) exp(-L s-^2 / 2)`` (no overflow). The fitted beam lives in
the telescope's direction-cosine plane: for a beam centred off axis at (x*, y*) its
shape on the sky is the linear map from direction-cosine offsets to the beam-frame
tangent plane (determinant z* = sqrt(1 - x*^2 - y*^2): the sky solid angle is
0.48 % larger than 2 pi sigma_+ sigma_- for the paper's centre), which
:func:`sky_sigmas` applies before the closed form.

Centre
------
B_l is symmetrised about the beam's centroid (first moment), for every beam kind: a
Gaussian's centroid is its centre; a Gauss-Hermite beam's is computed from its
coefficients (:mod:`.hermite`), a grid beam's from the grid (:func:`grid_window`,
which can also take the peak or a given point). For a comatic beam the choice
matters at high l (see docs/window.md): the window applies to a map whose pointing
is that centre.

Sidelobes
---------
With a fraction f_sl of the beam's power beyond a main-beam boundary, the whole beam
normalised to unit integral over 4 pi has the window
B_l = (1 - f_sl) B_l(main) + f_sl B_l(sidelobes), B_l(main) the window of the beam
truncated at the boundary (so that the power beyond it is counted once, in f_sl) and
B_l(sidelobes) that of the power beyond it (:mod:`.sidelobes`: from the beam model's grid
where known). With f_sl alone, B_l(sidelobes) = 0 for l >= 1 (far sidelobes: exact at high
l, low by at most f_sl B_l(far) at the lowest multipoles) and B_0 = 1. f_sl is drawn per
posterior draw as the T_b budget draws it (:mod:`beaminfer.products.budget.compute`): a
normal of mean f_sl and sd ``rel_error * f_sl`` truncated to [0, 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.beams.harmonics import beam_frame_basis, blm_from_offsets
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import WindowError
from beaminfer.products.window.hermite import hermite_windows

#: The B_l^2 level up to which the window is reported and checked.
BL2_FLOOR = 1e-3
#: Central credible intervals, as (name, lower quantile, upper quantile).
BANDS = (("68", 0.15865525393145707, 0.8413447460685429), ("95", 0.025, 0.975))
#: The fraction of draws the simultaneous band holds at every l at once.
SIMULTANEOUS_LEVEL = 0.95
#: What the simultaneous band is (window.json records it).
SIMULTANEOUS_RULE = (
    "median_l +- c sd_l of B_l^2, c the 95 % quantile over draws of max_l |B_l^2 - median_l| "
    "/ sd_l (l with sd_l > 0): 95 % of the draws lie inside at every l at once"
)


def check_lmax(lmax) -> int:
    """The multipole limit as an int, refused below 2.

    Parameters
    ----------
    lmax : int
        Largest multipole.

    Returns
    -------
    int
        ``lmax``.

    Raises
    ------
    WindowError
        ``lmax`` is not an integer >= 2.
    """
    if isinstance(lmax, bool) or not isinstance(lmax, int | np.integer) or lmax < 2:
        raise WindowError(f"lmax must be an integer >= 2, got {lmax!r}")
    return int(lmax)


def gaussian_window(sigma_plus_rad, sigma_minus_rad, lmax: int) -> np.ndarray:
    """Azimuthally averaged window of elliptical Gaussians, the closed form (small angle).

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad : float or array_like, shape (n,)
        Dispersions along the major and minor axes on the sky (radians).
    lmax : int
        Largest multipole.

    Returns
    -------
    numpy.ndarray
        B_l, shape (lmax + 1,) for scalars, else (n, lmax + 1); B_0 = 1.
    """
    from scipy.special import ive

    lmax = check_lmax(lmax)
    sp = np.asarray(sigma_plus_rad, dtype=np.float64)
    sm = np.asarray(sigma_minus_rad, dtype=np.float64)
    scalar = sp.ndim == 0 and sm.ndim == 0
    sp, sm = np.broadcast_arrays(np.atleast_1d(sp), np.atleast_1d(sm))
    big = np.maximum(sp, sm)[:, None] ** 2
    small = np.minimum(sp, sm)[:, None] ** 2
    ell = np.arange(lmax + 1, dtype=np.float64)
    big_l = (ell * (ell + 1.0))[None, :]
    out = ive(0, big_l * (0.25 * (big - small))) * np.exp(-0.5 * big_l * small)
    return out[0] if scalar else out


def sky_ellipse(sigma_arcmin, r, eps_deg, x_star: float, y_star: float):
    """Principal dispersions and major-axis angle on the sky of Eq. 1 beams.

    The direction-cosine offsets (dx, dy) of a beam centred at (x*, y*) are a linear
    map M of the beam-frame tangent-plane coordinates (the frame of
    :func:`beaminfer.beams.harmonics.beam_frame_basis`); the sky covariance is
    M^-1 C M^-T with C = R(eps)^T diag(s+^2, s-^2) R(eps), whose eigenvalues are
    returned. The centre enters only through M (a 1e-5 effect per arcmin), so one
    centre serves all draws.

    Parameters
    ----------
    sigma_arcmin, r, eps_deg : float or array_like, shape (n,)
        Eq. 1 parameters: sigma = sqrt(s+ s-), r = s+ / s-, major-axis angle.
    x_star, y_star : float
        Beam centre in telescope direction cosines (0, 0: no projection).

    Returns
    -------
    tuple of numpy.ndarray
        (sigma_+, sigma_-) on the sky in radians and psi, the major axis's angle in the
        beam frame (from x_B towards y_B, radians in (-pi/2, pi/2]), each of the
        broadcast shape.
    """
    sig = np.asarray(sigma_arcmin, dtype=np.float64) * RAD_PER_ARCMIN
    r = np.asarray(r, dtype=np.float64)
    eps = np.deg2rad(np.asarray(eps_deg, dtype=np.float64))
    vp, vm = sig**2 * r, sig**2 / r
    c, s = np.cos(eps), np.sin(eps)
    # C = R^T diag(vp, vm) R, R = [[c, s], [-s, c]]
    cxx, cyy, cxy = vp * c * c + vm * s * s, vp * s * s + vm * c * c, (vp - vm) * c * s
    basis = beam_frame_basis(x_star, y_star)
    m = np.array([[basis[0, 0], basis[1, 0]], [basis[0, 1], basis[1, 1]]])
    a, b, cc, d = np.linalg.inv(m).ravel()  # Minv = [[a, b], [cc, d]]
    # S = Minv C Minv^T
    sxx = a * a * cxx + 2 * a * b * cxy + b * b * cyy
    syy = cc * cc * cxx + 2 * cc * d * cxy + d * d * cyy
    sxy = a * cc * cxx + (a * d + b * cc) * cxy + b * d * cyy
    half_tr, det = 0.5 * (sxx + syy), sxx * syy - sxy**2
    disc = np.sqrt(np.maximum(half_tr**2 - det, 0.0))
    psi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    return np.sqrt(half_tr + disc), np.sqrt(np.maximum(half_tr - disc, 0.0)), psi


def sky_sigmas(sigma_arcmin, r, eps_deg, x_star: float, y_star: float):
    """Principal dispersions on the sky of Eq. 1 beams fitted in direction cosines.

    The first two of :func:`sky_ellipse` (see there).

    Parameters
    ----------
    sigma_arcmin, r, eps_deg : float or array_like, shape (n,)
        Eq. 1 parameters: sigma = sqrt(s+ s-), r = s+ / s-, major-axis angle.
    x_star, y_star : float
        Beam centre in telescope direction cosines (0, 0: no projection).

    Returns
    -------
    tuple of numpy.ndarray
        (sigma_+, sigma_-) on the sky in radians, each of the broadcast shape.
    """
    sp, sm, _ = sky_ellipse(sigma_arcmin, r, eps_deg, x_star, y_star)
    return sp, sm


#: The points a window can be symmetrised about (see :func:`grid_window`).
CENTRES = ("centroid", "peak")


def grid_centre_offset(beam, centre="centroid") -> tuple[float, float]:
    """The offset from (x*, y*) of the point a tabulated beam is symmetrised about.

    Parameters
    ----------
    beam : beaminfer.instrument.grid_beam.GridBeam
        The tabulated power pattern.
    centre : {"centroid", "peak"} or (float, float)
        The power-weighted mean offset over the whole grid (the first moment, the
        convention of the Gauss-Hermite windows, :mod:`.hermite`), the peak
        (:meth:`~beaminfer.instrument.grid_beam.GridBeam.peak_offset`), or a given
        offset (u0, v0) from (x*, y*) in direction cosines.

    Returns
    -------
    tuple of float
        (u0, v0) in direction cosines.

    Raises
    ------
    WindowError
        An unknown ``centre``.
    """
    if isinstance(centre, tuple | list | np.ndarray) and len(centre) == 2:
        u0, v0 = (float(c) for c in centre)
        if not (math.isfinite(u0) and math.isfinite(v0)):
            raise WindowError(f"centre offset must be finite, got {centre!r}")
        return u0, v0
    if centre not in CENTRES:
        raise WindowError(f"centre must be one of {CENTRES} or an offset (u0, v0), got {centre!r}")
    if centre == "peak":
        return beam.peak_offset()
    p = beam.power
    total = float(p.sum())
    return float(p.sum(axis=1) @ beam.u_rad / total), float(p.sum(axis=0) @ beam.v_rad / total)


def grid_window(
    beam,
    lmax: int,
    *,
    centre="centroid",
    oversample: int = 2,
    nphi: int = 256,
    outside_peak_rad: float | None = None,
) -> np.ndarray:
    """Azimuthally averaged window of a tabulated beam, by a spherical-harmonic transform.

    The beam is put on a Gauss-Legendre grid around its centroid (or peak: the pole of
    the symmetrisation, see :func:`grid_centre_offset`) with the exact projection of
    the off-axis direction-cosine grid onto the sky, transformed with ducc0
    (:func:`beaminfer.beams.harmonics.blm_from_offsets`, m = 0 only) and
    normalised to B_0 = 1. Zero outside the tabulated grid.

    Parameters
    ----------
    beam : beaminfer.instrument.grid_beam.GridBeam
        The tabulated power pattern.
    lmax : int
        Largest multipole.
    centre : {"centroid", "peak"} or (float, float)
        The point the beam is symmetrised about (:func:`grid_centre_offset`). An
        asymmetric (comatic) beam's window depends on it: for the physical-optics 30 GHz
        beam, whose peak sits 2.3' from its centroid, B_l^2 at l = 600 is 23 % higher
        about the peak.
    oversample : int
        Gauss-Legendre rings per (lmax + 1).
    nphi : int
        Points per ring (the azimuthal average's quadrature).
    outside_peak_rad : float, optional
        Transform only the power beyond this direction-cosine radius about the beam's
        peak (the budget's main-beam circle: the sidelobes' window,
        :func:`beaminfer.products.window.sidelobes.grid_outside_window`).

    Returns
    -------
    numpy.ndarray
        B_l, shape (lmax + 1,).
    """
    lmax = check_lmax(lmax)
    u0, v0 = grid_centre_offset(beam, centre)
    if outside_peak_rad is None:

        def response(dx, dy):
            return beam.response_offset(dx + u0, dy + v0)

    else:
        up, vp = beam.peak_offset()
        pu, pv = up - u0, vp - v0  # the peak, from the transform's centre

        def response(dx, dy):
            val = beam.response_offset(dx + u0, dy + v0)
            return np.where((dx - pu) ** 2 + (dy - pv) ** 2 > outside_peak_rad**2, val, 0.0)

    half = math.hypot(
        max(abs(beam.u_rad[0] - u0), abs(beam.u_rad[-1] - u0)),
        max(abs(beam.v_rad[0] - v0), abs(beam.v_rad[-1] - v0)),
    )
    blm = blm_from_offsets(
        response,
        lmax,
        0,
        x0=beam.x_star + u0,
        y0=beam.y_star + v0,
        theta_max_rad=1.01 * half,
        oversample=oversample,
        nphi=nphi,
    )
    ell = np.arange(lmax + 1)
    return blm.real * np.sqrt(4.0 * np.pi / (2 * ell + 1))


def sidelobe_draws(n: int, fraction: float, rel_error: float, seed: int = 0) -> np.ndarray:
    """Draws of the sidelobe fraction f_sl, as the T_b budget draws it.

    Parameters
    ----------
    n : int
        Number of draws.
    fraction : float
        Central f_sl, in [0, 1).
    rel_error : float
        1-sigma error of f_sl relative to ``fraction`` (0: fixed).
    seed : int
        Seed of the draws.

    Returns
    -------
    numpy.ndarray
        ``n`` draws of a normal N(f_sl, (rel_error f_sl)^2) truncated to [0, 1).

    Raises
    ------
    WindowError
        ``fraction`` outside [0, 1) or ``rel_error`` negative.
    """
    from scipy.special import ndtr, ndtri

    for name, v in (("sidelobe_fraction", fraction), ("sidelobe_rel_error", rel_error)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise WindowError(f"{name} must be a finite number, got {v!r}")
    if not 0.0 <= fraction < 1.0:
        raise WindowError(f"sidelobe_fraction must be in [0, 1), got {fraction}")
    if rel_error < 0.0:
        raise WindowError(f"sidelobe_rel_error must be >= 0, got {rel_error}")
    sd = rel_error * fraction
    if sd == 0.0:
        return np.full(n, float(fraction))
    u = np.random.default_rng([seed, 17]).random(n)
    lo, hi = ndtr(-fraction / sd), ndtr((1.0 - fraction) / sd)
    z = ndtri(np.clip(lo + u * (hi - lo), 1e-300, 1.0 - 1e-16))
    return np.minimum(fraction + sd * z, 1.0 - 1e-12)


def with_sidelobes(bl: np.ndarray, f_sl, bl_sidelobes=None) -> np.ndarray:
    """The window of main beam plus sidelobes, normalised over 4 pi.

    Parameters
    ----------
    bl : numpy.ndarray, shape (..., lmax + 1)
        Main-beam windows, B_0 = 1 (truncated at the main-beam boundary where
        ``bl_sidelobes`` is the window of the power beyond it:
        :mod:`beaminfer.products.window.sidelobes`).
    f_sl : float or array_like, shape (...)
        Sidelobe fractions, one per window.
    bl_sidelobes : numpy.ndarray, shape (lmax + 1,), optional
        B_l(sidelobes), B_0 = 1; None: far sidelobes, 0 for l >= 1 (see the module
        docstring).

    Returns
    -------
    numpy.ndarray
        (1 - f_sl) B_l + f_sl B_l(sidelobes); B_0 = 1.
    """
    f = np.asarray(f_sl, dtype=np.float64)[..., None]
    out = (1.0 - f) * bl
    if bl_sidelobes is not None:
        out = out + f * np.asarray(bl_sidelobes, dtype=np.float64)[: bl.shape[-1]]
    out[..., 0] = 1.0
    return out


def first_below(values: np.ndarray, level: float = BL2_FLOOR) -> int | None:
    """The first index where ``values`` reaches ``level`` or less.

    Parameters
    ----------
    values : numpy.ndarray, shape (lmax + 1,)
        A decreasing function of l (B_l^2).
    level : float
        The threshold.

    Returns
    -------
    int or None
        That l, None when ``values`` stays above ``level`` up to lmax.
    """
    below = np.nonzero(np.asarray(values) <= level)[0]
    return int(below[0]) if below.size else None


def simultaneous_factor(draws: np.ndarray, level: float = SIMULTANEOUS_LEVEL) -> float:
    """c of the simultaneous band: the ``level`` quantile of max_l |x_l - median_l| / sd_l.

    Parameters
    ----------
    draws : numpy.ndarray, shape (n_draws, n_l)
        Posterior draws (of B_l^2).
    level : float
        The fraction of the draws to hold at every l at once.

    Returns
    -------
    float
        c (0 when no l has a spread: every draw is then the median).
    """
    x = np.asarray(draws, dtype=np.float64)
    med = np.median(x, axis=0)
    sd = np.std(x, axis=0, ddof=1)
    ok = sd > 0
    if not np.any(ok):
        return 0.0
    t = np.max(np.abs(x[:, ok] - med[ok]) / sd[ok], axis=1)
    return float(np.quantile(t, level))


def simultaneous_band(draws: np.ndarray, level: float = SIMULTANEOUS_LEVEL) -> tuple:
    """A band that holds a fraction ``level`` of the draws at every l at once.

    median_l +- c sd_l, c = :func:`simultaneous_factor`: for draws of one mode (perfectly
    correlated over l) c is the pointwise value (1.96 for a normal at 95 %), for
    independent l the quantile of the largest of the n |z|. Where sd_l = 0 (l = 0:
    B_0 = 1) the band is the median.

    Parameters
    ----------
    draws : numpy.ndarray, shape (n_draws, n_l)
        Posterior draws of B_l^2.
    level : float
        The fraction of the draws held at every l.

    Returns
    -------
    tuple of numpy.ndarray
        (lo, hi), each shape (n_l,).
    """
    x = np.asarray(draws, dtype=np.float64)
    med = np.median(x, axis=0)
    sd = np.std(x, axis=0, ddof=1)
    c = simultaneous_factor(x, level)
    return med - c * sd, med + c * sd


@dataclass(frozen=True)
class WindowStats:
    """The bands, fractional error and covariance eigenmodes of B_l over draws.

    Attributes
    ----------
    ell : numpy.ndarray
        0 .. lmax.
    bl, bl2 : dict of numpy.ndarray
        Keys ``median``, ``lo68``, ``hi68``, ``lo95``, ``hi95``: quantiles over draws of
        B_l and of B_l^2; ``bl2`` also ``slo95``, ``shi95``: the simultaneous 95 % band
        of B_l^2 (:func:`simultaneous_band`).
    frac_err_bl2 : numpy.ndarray
        sd(B_l^2) / median(B_l^2) over draws.
    eigenvalues, variance_fraction : numpy.ndarray, shape (k,)
        The largest eigenvalues of the covariance of B_l over draws, and the share
        of its trace each explains.
    eigenvectors : numpy.ndarray, shape (lmax + 1, k)
        Unit eigenvectors; the 1-sigma mode k is sqrt(eigenvalue_k) eigenvector_k.
    n_draws : int
        Number of draws.
    l_floor : int
        First l where the median B_l^2 reaches :data:`BL2_FLOOR`.
    simultaneous_c : float or tuple of float
        c of the simultaneous band (:func:`simultaneous_factor`); an envelope's, one per
        model (:mod:`.envelope`).
    covariance : numpy.ndarray, shape (lmax + 1, lmax + 1), or None
        cov(B_l, B_l') over the draws (what the eigenmodes are the leading part of).
    floor_reached : bool
        Whether the median B_l^2 reaches :data:`BL2_FLOOR` by lmax (else ``l_floor`` is
        lmax: the bands are checked and reported up to lmax).
    """

    ell: np.ndarray
    bl: dict
    bl2: dict
    frac_err_bl2: np.ndarray
    eigenvalues: np.ndarray
    variance_fraction: np.ndarray
    eigenvectors: np.ndarray
    n_draws: int
    l_floor: int
    simultaneous_c: float | tuple = math.nan
    covariance: np.ndarray | None = None
    floor_reached: bool = True

    @property
    def modes(self) -> np.ndarray:
        """The 1-sigma eigenmodes, shape (lmax + 1, k)."""
        return self.eigenvectors * np.sqrt(np.maximum(self.eigenvalues, 0.0))


def _quantiles(x: np.ndarray) -> dict:
    qs = [0.5] + [q for _, lo, hi in BANDS for q in (lo, hi)]
    vals = np.quantile(x, qs, axis=0)
    out = {"median": vals[0]}
    for i, (name, _, _) in enumerate(BANDS):
        out[f"lo{name}"], out[f"hi{name}"] = vals[1 + 2 * i], vals[2 + 2 * i]
    return out


def window_covariance(bl_draws: np.ndarray) -> np.ndarray:
    """cov(B_l, B_l') over draws (ddof 1).

    Parameters
    ----------
    bl_draws : numpy.ndarray, shape (n_draws, lmax + 1)
        Window draws.

    Returns
    -------
    numpy.ndarray
        Shape (lmax + 1, lmax + 1).
    """
    x = bl_draws - bl_draws.mean(axis=0)
    return (x.T @ x) / max(x.shape[0] - 1, 1)


def eigenmodes(
    bl_draws: np.ndarray, n_modes: int, cov: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The leading eigenpairs of the covariance of B_l over draws.

    Parameters
    ----------
    bl_draws : numpy.ndarray, shape (n_draws, lmax + 1)
        Window draws.
    n_modes : int
        How many eigenpairs to keep.
    cov : numpy.ndarray, optional
        Their covariance, where already computed (:func:`window_covariance`).

    Returns
    -------
    tuple of numpy.ndarray
        Eigenvalues (decreasing), the share of the covariance's trace each explains, and
        unit eigenvectors as columns, each signed so that its largest element is positive.
    """
    from scipy.linalg import eigh

    if cov is None:
        cov = window_covariance(bl_draws)
    k = min(int(n_modes), cov.shape[0])
    w, v = eigh(cov, subset_by_index=[cov.shape[0] - k, cov.shape[0] - 1])
    w, v = w[::-1], v[:, ::-1]
    sign = np.sign(v[np.argmax(np.abs(v), axis=0), np.arange(k)])
    v = v * np.where(sign == 0, 1.0, sign)
    trace = float(np.trace(cov))
    return w, (w / trace if trace > 0 else np.zeros_like(w)), v


def window_stats(bl_draws: np.ndarray, n_modes: int = 5) -> WindowStats:
    """Median, 68/95 % bands, the simultaneous 95 % band, sd(B_l^2)/B_l^2 and eigenmodes.

    Parameters
    ----------
    bl_draws : numpy.ndarray, shape (n_draws, lmax + 1)
        Window draws (B_0 = 1).
    n_modes : int
        Number of covariance eigenmodes.

    Returns
    -------
    WindowStats
        The summary.

    Raises
    ------
    WindowError
        Fewer than 2 draws. (An lmax where the median B_l^2 is still above
        :data:`BL2_FLOOR` is the user's: ``floor_reached`` is then False.)
    """
    bl_draws = np.asarray(bl_draws, dtype=np.float64)
    if bl_draws.ndim != 2 or bl_draws.shape[0] < 2:
        raise WindowError(f"need (n_draws >= 2, lmax + 1) window draws, got {bl_draws.shape}")
    bl2_draws = bl_draws**2
    bl, bl2 = _quantiles(bl_draws), _quantiles(bl2_draws)
    c = simultaneous_factor(bl2_draws)
    sd2 = np.std(bl2_draws, axis=0, ddof=1)
    bl2["slo95"], bl2["shi95"] = bl2["median"] - c * sd2, bl2["median"] + c * sd2
    lmax = bl_draws.shape[1] - 1
    l_floor = first_below(bl2["median"])
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = sd2 / bl2["median"]
    cov = window_covariance(bl_draws)
    w, share, v = eigenmodes(bl_draws, n_modes, cov)
    return WindowStats(
        ell=np.arange(lmax + 1),
        bl=bl,
        bl2=bl2,
        frac_err_bl2=frac,
        eigenvalues=w,
        variance_fraction=share,
        eigenvectors=v,
        n_draws=bl_draws.shape[0],
        l_floor=lmax if l_floor is None else l_floor,
        simultaneous_c=c,
        covariance=cov,
        floor_reached=l_floor is not None,
    )


def needed_lmax(sigma_plus_rad: float, sigma_minus_rad: float, level: float = BL2_FLOOR) -> int:
    """The smallest l where a Gaussian beam's B_l^2 reaches ``level``.

    Parameters
    ----------
    sigma_plus_rad, sigma_minus_rad : float
        Sky dispersions of the beam.
    level : float
        The B_l^2 threshold.

    Returns
    -------
    int
        That l (what ``lmax`` must reach).
    """
    s2 = float(sigma_plus_rad) * float(sigma_minus_rad)
    guess = int(math.ceil(math.sqrt(-2.0 * math.log(level) / s2))) + 16
    while True:
        l_at = first_below(gaussian_window(sigma_plus_rad, sigma_minus_rad, guess) ** 2, level)
        if l_at is not None:
            return l_at
        guess *= 2


def beam_window(beam, lmax: int, centre="centroid") -> np.ndarray:
    """The azimuthally averaged window of one known beam.

    Parameters
    ----------
    beam : GaussianBeam or GridBeam
        A Gaussian (:mod:`beaminfer.instrument.beams`: closed form on the sky at its
        centre) or a tabulated beam (:func:`grid_window`).
    lmax : int
        Largest multipole.
    centre : {"centroid", "peak"}
        The point a grid beam is symmetrised about (:func:`grid_window`; a Gaussian's
        centroid and peak coincide).

    Returns
    -------
    numpy.ndarray
        B_l, shape (lmax + 1,), B_0 = 1.
    """
    if hasattr(beam, "power"):
        return grid_window(beam, lmax, centre=centre)
    sp, sm = sky_sigmas(beam.sigma_arcmin, beam.r, beam.eps_deg, beam.x_star, beam.y_star)
    return gaussian_window(sp, sm, lmax)


def shape_coordinates(r, eps_deg) -> tuple[np.ndarray, np.ndarray]:
    """(g1, g2) = ln r (cos 2 eps, sin 2 eps) of reported draws (:mod:`beaminfer.infer.params`).

    Parameters
    ----------
    r, eps_deg : array_like
        Axis ratio (>= 1) and major-axis angle.

    Returns
    -------
    tuple of numpy.ndarray
        g1, g2.
    """
    eta = np.log(np.asarray(r, dtype=np.float64))
    two_eps = np.deg2rad(2.0 * np.asarray(eps_deg, dtype=np.float64))
    return eta * np.cos(two_eps), eta * np.sin(two_eps)


def draw_windows(
    draws,
    lmax: int,
    f_sl=None,
    *,
    radius_rad: float | None = None,
    bl_sidelobes=None,
    centre: str = "centroid",
) -> np.ndarray:
    """B_l of every posterior draw of an Eq. 1 or Gauss-Hermite beam.

    Parameters
    ----------
    draws : WindowDraws
        The beam draws (:func:`beaminfer.products.window.read.read_window_draws`);
        with ``order`` > 0 a ``hermite<order>`` beam (:mod:`.hermite`: the transform of
        the Gaussian times its series, about its centroid), else the closed form.
    lmax : int
        Largest multipole.
    f_sl : array_like, shape (n_draws,), optional
        Sidelobe fractions per draw (:func:`sidelobe_draws`); None: main beam only.
    radius_rad : float, optional
        The main-beam boundary: a Gauss-Hermite beam is truncated at this sky radius about
        each draw's centroid (``hermite_windows(rho_cut_rad=...)``); a Gaussian's closed
        form is not (its power beyond 2.5 FWHM, exp(-R^2 / (2 sigma_+^2)), is 3e-6 for the
        30 GHz beam: :func:`beaminfer.products.window.sidelobes.gaussian_truncation_bound`).
    bl_sidelobes : numpy.ndarray, shape (lmax + 1,), optional
        B_l(sidelobes) (:func:`with_sidelobes`); None: far sidelobes.
    centre : {"centroid", "gaussian"}
        The point a Gauss-Hermite beam is symmetrised about (``hermite_windows``); a
        Gaussian's centroid is its centre, so the closed form serves both.

    Returns
    -------
    numpy.ndarray
        B_l, shape (n_draws, lmax + 1).
    """
    x0, y0 = float(np.mean(draws.x_star)), float(np.mean(draws.y_star))
    if getattr(draws, "order", 0):
        bl = hermite_windows(
            draws.sigma_arcmin,
            *shape_coordinates(draws.r, draws.eps_deg),
            draws.coeffs,
            draws.order,
            lmax,
            x_star=x0,
            y_star=y0,
            rho_cut_rad=radius_rad,
            centre=centre,
        )
    else:
        sp, sm = sky_sigmas(draws.sigma_arcmin, draws.r, draws.eps_deg, x0, y0)
        bl = gaussian_window(np.atleast_1d(sp), np.atleast_1d(sm), lmax)
    return bl if f_sl is None else with_sidelobes(bl, f_sl, bl_sidelobes)
