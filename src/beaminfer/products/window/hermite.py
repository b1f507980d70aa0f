"""The window function of Gauss-Hermite (``hermite<n>``) beams, by a batched Hankel transform.

The beam of a ``hermite<n>`` posterior draw is the model's own response
(:func:`beaminfer.infer.physics.hermite_response`, in direction-cosine offsets u
from the Gaussian's centre (x*, y*)): an elliptical Gaussian times its
Gauss-Hermite series. Its azimuthally symmetrised window is computed in the same
small-angle (flat-sky) approximation as the Gaussian closed form
(:func:`beaminfer.products.window.compute.gaussian_window`), so that the two agree
to rounding when every coefficient is zero:

1. the sky tangent plane at the beam centre: u = M s with M the projection of
   :func:`beaminfer.products.window.compute.sky_sigmas` (one M, at the draws' mean
   centre);
2. the beam on a polar grid about its *centroid* in s (Gauss-Legendre in the
   radius rho out to 10 sky sigma_+ past the centroid, ``n_phi`` uniform azimuths),
   averaged over the azimuth: b(rho);
3. the Hankel transform B(k) = int b(rho) J0(k rho) rho d rho / int b(rho) rho d rho
   at k = sqrt(l (l + 1)) (the closed form's L), so B_0 = 1.

Centre
------
The symmetrised window depends on the point it is symmetrised about: a beam
rotated about a point d away from its centroid is smeared, B_l falls by about
J0(l d). The centroid (first moment) is the point that smears least and is a
property of the beam alone; for the odd (coma-like) Gauss-Hermite modes it is not
the Gaussian part's centre (x*, y*). Its offset is exact here: in whitened
coordinates w the centroid is ``sum a_ij (mu_i m_j, m_i mu_j) / (1 + sum a_ij m_i m_j)``
with m_k and mu_k the zeroth and first moments of ``h_k(x) exp(-x^2 / 2)``
(:func:`line_moments`). The grid-beam window (``grid_window(centre="centroid")``) uses
the same convention, so a tabulated beam and its Gauss-Hermite fit are compared
about the same point.

Wings
-----
A ``hermite<n>w`` draw (``wing<k>`` among its coefficients) adds the radial wing
profile of :mod:`beaminfer.beams.wings`, sum c_k g_k(|w|), to the beam on the polar
grid (|w|^2 = 2 (alpha + beta rho + gamma rho^2) along each ray), and its plane
integral sum c_k I_k to the centroid's normalisation (the profile is radial about
(x*, y*): no first moment of its own). The grid reaches past the wings' outer end
(|w| = W_OUT = 8 < 10 sigma_+).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.beams import registry, shapelets, wings
from beaminfer.beams.harmonics import beam_frame_basis
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import WindowError

#: The points a Gauss-Hermite window can be symmetrised about.
CENTRES = ("centroid", "gaussian")
#: Polar-grid radius in units of the largest sky sigma_+ over the draws (past the centroid).
RHO_MAX_SIGMAS = 10.0


def line_moments(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Zeroth and first moments of the Hermite functions on the line, over sqrt(2 pi).

    Parameters
    ----------
    order : int
        Highest degree n.

    Returns
    -------
    tuple of numpy.ndarray, shape (n + 1,)
        ``m_k = int h_k(x) exp(-x^2/2) dx / sqrt(2 pi)`` and
        ``mu_k = int x h_k(x) exp(-x^2/2) dx / sqrt(2 pi)`` (Gauss-Hermite quadrature,
        exact for these polynomials).
    """
    t, wt = np.polynomial.hermite.hermgauss(order // 2 + 8)
    x = math.sqrt(2.0) * t
    h = np.array(shapelets.hermite_values(x, order))
    m = (h * wt).sum(axis=1) / math.sqrt(math.pi)
    mu = (h * x * wt).sum(axis=1) / math.sqrt(math.pi)
    return m, mu


def coefficient_matrix(coeffs: dict, order: int, n: int) -> np.ndarray:
    """The coefficients as an (n, n_modes) array in the order of :func:`shapelets.modes`.

    Parameters
    ----------
    coeffs : dict
        ``a<i><j>`` -> scalar or array of n draws.
    order : int
        The highest order.
    n : int
        Number of draws.

    Returns
    -------
    numpy.ndarray
        Shape (n, n_modes).
    """
    names = shapelets.coefficient_names(order)
    return np.stack(
        [np.broadcast_to(np.asarray(coeffs[k], dtype=np.float64), (n,)) for k in names], axis=1
    )


def coefficient_square(a: np.ndarray, order: int) -> np.ndarray:
    """The coefficients as matrices ``A[i, j] = a_ij`` (zero outside 3 <= i + j <= n).

    Parameters
    ----------
    a : numpy.ndarray, shape (n, n_modes)
        Coefficients (:func:`coefficient_matrix`).
    order : int
        The highest order.

    Returns
    -------
    numpy.ndarray, shape (n, order + 1, order + 1)
    """
    out = np.zeros((a.shape[0], order + 1, order + 1))
    for k, (i, j) in enumerate(shapelets.modes(order)):
        out[:, i, j] = a[:, k]
    return out


def whitened_series(w1, w2, amat: np.ndarray, order: int) -> np.ndarray:
    """The Gauss-Hermite factor ``1 + sum a_ij h_i(w1) h_j(w2)`` for a batch of draws.

    :func:`beaminfer.beams.shapelets.series` with one coefficient set per leading row;
    a pure evaluation helper (it belongs with the model's, in :mod:`.shapelets`).

    Parameters
    ----------
    w1, w2 : numpy.ndarray, shape (k, ...)
        Whitened offsets (:func:`beaminfer.beams.shapelets.whitened`), one leading row
        per draw.
    amat : numpy.ndarray, shape (k, order + 1, order + 1)
        :func:`coefficient_square` of the k draws.
    order : int
        The highest order.

    Returns
    -------
    numpy.ndarray
        The factor, the shape of ``w1``.
    """
    h1 = shapelets.hermite_values(w1, order)
    h2 = shapelets.hermite_values(w2, order)
    pad = (slice(None),) + (None,) * (np.ndim(w1) - 1)
    series = 1.0
    for i in range(order + 1):
        js = [j for j in range(order + 1 - i) if i + j >= registry.MIN_ORDER]
        if not js:
            continue
        inner = amat[:, i, js[0]][pad] * h2[js[0]]
        for j in js[1:]:
            inner = inner + amat[:, i, j][pad] * h2[j]
        series = series + h1[i] * inner
    return series + np.zeros(np.shape(w1))


def whitened_beam(w1, w2, amat: np.ndarray, order: int) -> np.ndarray:
    """The Gauss-Hermite beam at whitened offsets: exp(-|w|^2/2) (1 + h(w1)^T A h(w2)).

    The model's response (:func:`beaminfer.infer.physics.hermite_response`, whose
    whitened offsets are ``w = A u``, :func:`whitening_matrices`), one coefficient set
    per leading row.

    Parameters
    ----------
    w1, w2 : numpy.ndarray, shape (k, ...)
        Whitened offsets.
    amat : numpy.ndarray, shape (k, order + 1, order + 1)
        :func:`coefficient_square` of the k draws.
    order : int
        The highest order.

    Returns
    -------
    numpy.ndarray
        The response (the Gaussian part's peak is 1), the shape of ``w1``.
    """
    return np.exp(-0.5 * (np.square(w1) + np.square(w2))) * whitened_series(w1, w2, amat, order)


def lagrange_matrix(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """L with p(x_q) = sum_m L[q, m] p(nodes_m) for every polynomial p of degree < len(nodes).

    Parameters
    ----------
    nodes : numpy.ndarray, shape (m,)
        Distinct interpolation nodes (Chebyshev nodes keep L well conditioned).
    x : numpy.ndarray, shape (q,)
        Where to evaluate.

    Returns
    -------
    numpy.ndarray, shape (q, m)
    """
    diff = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(diff, 1.0)
    out = np.ones((x.size, nodes.size))
    for mi in range(nodes.size):
        for j in range(nodes.size):
            if j != mi:
                out[:, mi] *= (x - nodes[j]) / diff[mi, j]
    return out


def whitened_centroid(a: np.ndarray, order: int, wing_mass=None) -> np.ndarray:
    """The beam's centroid in the whitened coordinates w of :mod:`beaminfer.beams.shapelets`.

    Parameters
    ----------
    a : numpy.ndarray, shape (n, n_modes)
        Coefficients (:func:`coefficient_matrix`).
    order : int
        The highest order.
    wing_mass : numpy.ndarray, shape (n,), optional
        A radial wing profile's ``sum c_k I_k`` (:func:`beaminfer.beams.wings.plane_mass`):
        radial about the Gaussian's centre, it adds to the beam's integral only.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        (w1, w2) of the centroid (0 for all-zero coefficients).
    """
    m, mu = line_moments(order)
    ij = shapelets.modes(order)
    zero = np.array([m[i] * m[j] for i, j in ij])
    first = np.array([[mu[i] * m[j] for i, j in ij], [m[i] * mu[j] for i, j in ij]])
    norm = 1.0 + a @ zero
    if wing_mass is not None:
        norm = norm + wing_mass
    return (a @ first.T) / norm[:, None]


def wing_amplitudes(coeffs: dict, n: int):
    """The standardised wing amplitudes of n draws as an (n, N_WINGS) array, or None.

    Parameters
    ----------
    coeffs : dict
        The draws' coefficients; ``wing<k>`` -> draws for a ``hermite<n>w`` beam.
    n : int
        Number of draws.

    Returns
    -------
    numpy.ndarray or None
        None when ``coeffs`` has no wing amplitudes.
    """
    if not wings.names_in(coeffs):
        return None
    return np.stack(
        [np.broadcast_to(np.asarray(coeffs[k], dtype=np.float64), (n,)) for k in wings.NAMES],
        axis=1,
    )


def centroid_offsets(sigma_arcmin, g1, g2, coeffs: dict, order: int) -> np.ndarray:
    """Offsets of the beams' centroids from their Gaussian parts' centres (x*, y*).

    Parameters
    ----------
    sigma_arcmin, g1, g2 : array_like, shape (n,)
        The Gaussian part per draw.
    coeffs : dict
        ``a<i><j>`` -> array of n draws.
    order : int
        The Gauss-Hermite order.

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        (dx, dy) in direction cosines: u = A^-1 w of :func:`whitened_centroid`.
    """
    sig, g1, g2, a = draw_arrays(sigma_arcmin, g1, g2, coeffs, order)
    a_inv = np.linalg.inv(whitening_matrices(sig, g1, g2))
    b = wing_amplitudes(coeffs, sig.size)
    mass = None if b is None else wings.plane_mass(dict(zip(wings.NAMES, b.T, strict=True)))
    return np.einsum("nij,nj->ni", a_inv, whitened_centroid(a, order, mass))


def draw_arrays(sigma_arcmin, g1, g2, coeffs: dict, order: int) -> tuple:
    """The draws of a Gauss-Hermite beam as float arrays of one length n.

    Parameters
    ----------
    sigma_arcmin, g1, g2 : array_like
        The Gaussian part per draw (scalars broadcast to the draws of sigma).
    coeffs : dict
        ``a<i><j>`` -> scalar or array of n draws.
    order : int
        The Gauss-Hermite order.

    Returns
    -------
    tuple
        sigma (rad), g1, g2, each shape (n,), and :func:`coefficient_matrix` (n, n_modes).
    """
    sig = np.atleast_1d(np.asarray(sigma_arcmin, dtype=np.float64)) * RAD_PER_ARCMIN
    n = sig.size
    g1 = np.broadcast_to(np.asarray(g1, dtype=np.float64), (n,))
    g2 = np.broadcast_to(np.asarray(g2, dtype=np.float64), (n,))
    return sig, g1, g2, coefficient_matrix(coeffs, order, n)


def whitening_matrices(sigma_rad, g1, g2) -> np.ndarray:
    """A = sigma^-1 expm(-G/2) per draw: w = A u (:func:`shapelets.whitened`).

    Parameters
    ----------
    sigma_rad, g1, g2 : numpy.ndarray, shape (n,)
        The Gaussian part.

    Returns
    -------
    numpy.ndarray, shape (n, 2, 2)
    """
    eta = np.hypot(g1, g2)
    half = 0.5 * eta
    c = np.cosh(half)
    # sinh(eta/2)/eta, smooth at eta = 0
    s = np.where(eta < 1e-6, 0.5 + eta**2 / 48.0, np.sinh(half) / np.where(eta > 0, eta, 1.0))
    a = np.empty((np.size(sigma_rad), 2, 2))
    a[:, 0, 0] = c - s * g1
    a[:, 0, 1] = -s * g2
    a[:, 1, 0] = -s * g2
    a[:, 1, 1] = c + s * g1
    return a / np.asarray(sigma_rad, dtype=np.float64)[:, None, None]


def projection_matrix(x_star: float, y_star: float) -> np.ndarray:
    """M with u = M s: sky tangent-plane offsets s at (x*, y*) to direction-cosine offsets u.

    Parameters
    ----------
    x_star, y_star : float
        Beam centre (direction cosines).

    Returns
    -------
    numpy.ndarray, shape (2, 2)
        The same M as :func:`beaminfer.products.window.compute.sky_sigmas`.
    """
    basis = beam_frame_basis(x_star, y_star)
    return np.array([[basis[0, 0], basis[1, 0]], [basis[0, 1], basis[1, 1]]])


def azimuths_needed(axis_ratio: float, order: int) -> int:
    """Uniform azimuths that average the beam over a circle to ~1e-12 (relative).

    On a circle of radius q sigma_+ about the centre, the Gaussian's exponent varies as
    x cos 2 phi with x = q^2 (r^2 - 1) / 4 (r = sigma_+ / sigma_-): its Fourier
    coefficients fall as I_m(x) / I_0(x) ~ exp(-m^2 / (2 x)), below 1e-10 for
    m > sqrt(46 x), i.e. frequencies 2 m beyond 2 sqrt(46 x); the series adds harmonics up
    to the order. Taken at q = 8 (beyond it the beam is below 1e-13 of its peak), with a
    margin of 32 (the centroid shift and the series mix the harmonics).

    Parameters
    ----------
    axis_ratio : float
        Largest sky sigma_+ / sigma_- over the draws.
    order : int
        The Gauss-Hermite order.

    Returns
    -------
    int
        The number of azimuths, a multiple of 16, at least 48.
    """
    x = 16.0 * max(float(axis_ratio) ** 2 - 1.0, 0.0)
    n = 2 * math.ceil(math.sqrt(46.0 * x)) + int(order) + 32
    return max(48, 16 * math.ceil(n / 16))


def radii_needed(k_rho_max: float) -> int:
    """Gauss-Legendre radii for the Hankel transform out to k rho_max (radians).

    The integrand b(rho) J0(k rho) rho has about k rho_max / pi half-periods on
    [0, rho_max]; Gauss-Legendre with half as many nodes as the phase (plus 32 for the
    beam's own profile) integrates it to rounding (checked against 300 nodes to lmax
    3000 in tests/products/test_window_hermite.py).

    Parameters
    ----------
    k_rho_max : float
        sqrt(lmax (lmax + 1)) times the grid's radius.

    Returns
    -------
    int
        The number of radii, a multiple of 16.
    """
    return 16 * math.ceil((0.5 * float(k_rho_max) + 32) / 16)


@dataclass(frozen=True)
class PolarGrid:
    """The Gauss-Hermite beams of a batch of draws on polar grids about their centres.

    Built by :func:`polar_grid`; :meth:`beams` evaluates a chunk of draws on it. Each
    draw's grid is centred on its own centre ``c_s`` (sky tangent-plane coordinates s,
    components along x_B, y_B of the beam frame at the draws' mean (x*, y*)); the azimuth
    ``phi`` is measured from x_B towards y_B.

    Attributes
    ----------
    rho, w_rho : numpy.ndarray, shape (n_rho,)
        Gauss-Legendre radii (rad) and weights times rho (the area element).
    phi : numpy.ndarray, shape (n_phi,)
        Uniform azimuths.
    c_s : numpy.ndarray, shape (n, 2)
        The grid centres in s (the centroids, or zeros about the Gaussian centres).
    """

    rho: np.ndarray
    w_rho: np.ndarray
    phi: np.ndarray
    c_s: np.ndarray
    order: int
    amat: np.ndarray
    wing: np.ndarray | None
    cheb: np.ndarray
    interp: np.ndarray
    v: np.ndarray
    wc: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray

    @property
    def n(self) -> int:
        """Number of draws."""
        return int(self.c_s.shape[0])

    def beams(self, sl: slice) -> np.ndarray:
        """The draws ``sl``'s beams on the grid, shape (k, n_phi, n_rho), Gaussian peak 1."""
        cheb, v, wc, rho = self.cheb, self.v, self.wc, self.rho
        w1 = wc[sl, 0, None, None] + v[sl, 0, :, None] * cheb[None, None, :]
        w2 = wc[sl, 1, None, None] + v[sl, 1, :, None] * cheb[None, None, :]
        series = whitened_series(w1, w2, self.amat[sl], self.order) @ self.interp
        expo = self.alpha[sl, None, None] + rho * (
            self.beta[sl, :, None] + rho * self.gamma[sl, :, None]
        )
        beam = np.exp(-expo) * series
        b = self.wing
        if b is not None:  # |w|^2 = 2 expo; zero outside W_IN < |w| < W_OUT: the radii between
            vn, cn = np.hypot(v[sl, 0], v[sl, 1]), float(np.max(np.hypot(*wc[sl].T)))
            ring = (rho >= (wings.W_IN - cn) / vn.max()) & (rho <= (wings.W_OUT + cn) / vn.min())
            amp = {k: b[sl, i, None, None] for i, k in enumerate(wings.NAMES)}
            beam[:, :, ring] += wings.radial(2.0 * expo[:, :, ring], amp, np)
        return beam


def polar_grid(
    sigma_arcmin,
    g1,
    g2,
    coeffs: dict,
    order: int,
    lmax: int,
    *,
    x_star: float = 0.0,
    y_star: float = 0.0,
    centre: str = "centroid",
    n_rho: int | None = None,
    n_phi: int | None = None,
    rho_cut_rad: float | None = None,
) -> PolarGrid:
    """The polar grids of :func:`hermite_windows` (its parameters), ready to evaluate.

    Returns
    -------
    PolarGrid
    """
    sig, g1, g2, a = draw_arrays(sigma_arcmin, g1, g2, coeffs, order)
    n = sig.size
    m = projection_matrix(x_star, y_star)
    t = whitening_matrices(sig, g1, g2) @ m  # w = T s
    t_inv = np.linalg.inv(t)
    if centre not in CENTRES:
        raise WindowError(f"centre must be one of {CENTRES}, got {centre!r}")
    b = wing_amplitudes(coeffs, n)  # hermite<n>w: the radial wing profile's amplitudes
    mass = None if b is None else wings.plane_mass(dict(zip(wings.NAMES, b.T, strict=True)))
    c_s = np.einsum("nij,nj->ni", t_inv, whitened_centroid(a, order, mass))
    if centre == "gaussian":
        c_s = np.zeros_like(c_s)
    # sky dispersions: 1 / the singular values of T (largest: 1 / the smallest)
    sv = np.linalg.svd(t, compute_uv=False)
    s_plus = 1.0 / sv[:, -1]
    if n_phi is None:
        n_phi = azimuths_needed(float(np.max(sv[:, 0] / sv[:, -1])), order)
    # the wings end at |w| = W_OUT, i.e. within W_OUT sky sigma_+ of the Gaussian's centre
    rho_max = max(RHO_MAX_SIGMAS, wings.W_OUT) * float(np.max(s_plus))
    rho_max = rho_max + float(np.max(np.hypot(*c_s.T)))
    if rho_cut_rad is not None:  # the truncated (main) beam
        if not (math.isfinite(rho_cut_rad) and rho_cut_rad > 0):
            raise WindowError(f"rho_cut_rad must be > 0, got {rho_cut_rad!r}")
        rho_max = min(rho_max, float(rho_cut_rad))
    if n_rho is None:
        n_rho = radii_needed(math.sqrt(lmax * (lmax + 1.0)) * rho_max)
    x, wx = np.polynomial.legendre.leggauss(int(n_rho))
    rho = 0.5 * rho_max * (x + 1.0)
    w_rho = 0.5 * rho_max * wx * rho
    phi = 2.0 * np.pi * np.arange(int(n_phi)) / int(n_phi)
    # on the ray c + rho e_phi the series is a polynomial of degree <= order in rho:
    # evaluated at order + 1 Chebyshev nodes and interpolated (exactly) to the rho grid
    cheb = 0.5 * rho_max * (1.0 + np.cos(np.pi * (np.arange(order + 1) + 0.5) / (order + 1)))
    interp = lagrange_matrix(cheb, rho).T  # (order + 1, n_rho)
    v = np.einsum("nij,jp->nip", t, np.stack([np.cos(phi), np.sin(phi)]))  # T e_phi
    wc = np.einsum("nij,nj->ni", t, c_s)  # the centre in w
    # |w|^2 / 2 = alpha + beta rho + gamma rho^2 along each ray
    return PolarGrid(
        rho=rho,
        w_rho=w_rho,
        phi=phi,
        c_s=c_s,
        order=int(order),
        amat=coefficient_square(a, order),
        wing=b,
        cheb=cheb,
        interp=interp,
        v=v,
        wc=wc,
        alpha=0.5 * np.sum(wc**2, axis=1),
        beta=np.einsum("ni,nip->np", wc, v),
        gamma=0.5 * np.sum(v**2, axis=1),
    )


def hermite_windows(
    sigma_arcmin,
    g1,
    g2,
    coeffs: dict,
    order: int,
    lmax: int,
    *,
    x_star: float = 0.0,
    y_star: float = 0.0,
    centre: str = "centroid",
    n_rho: int | None = None,
    n_phi: int | None = None,
    chunk: int = 128,
    rho_cut_rad: float | None = None,
) -> np.ndarray:
    """Azimuthally symmetrised windows of Gauss-Hermite beams, in the flat-sky approximation.

    Parameters
    ----------
    sigma_arcmin, g1, g2 : array_like, shape (n,)
        The Gaussian part per draw (paper sigma; g = ln r (cos 2 eps, sin 2 eps)).
    coeffs : dict
        ``a<i><j>`` -> array of n draws (every name of
        :func:`beaminfer.beams.shapelets.coefficient_names` of ``order``).
    order : int
        The Gauss-Hermite order n (>= 3).
    lmax : int
        Largest multipole.
    x_star, y_star : float
        The beam centre (direction cosines) for the projection to the sky.
    centre : {"centroid", "gaussian"}
        Symmetrise about each draw's centroid (default; see the module docstring) or
        about its Gaussian part's centre (x*, y*).
    n_rho : int, optional
        Radial Gauss-Legendre nodes of the polar grid; default :func:`radii_needed`.
    n_phi : int, optional
        Azimuths of the polar grid; default :func:`azimuths_needed`.
    chunk : int
        Draws evaluated together.
    rho_cut_rad : float, optional
        Truncate each beam at this sky radius about its centre (the main-beam boundary of
        :mod:`beaminfer.products.window.sidelobes`): the radial quadrature is Gauss-Legendre
        over [0, min(rho_cut_rad, the grid's radius)], B_0 = 1 over the truncated beam.

    Returns
    -------
    numpy.ndarray
        B_l, shape (n, lmax + 1), B_0 = 1.
    """
    from scipy.special import j0

    grid = polar_grid(
        sigma_arcmin,
        g1,
        g2,
        coeffs,
        order,
        lmax,
        x_star=x_star,
        y_star=y_star,
        centre=centre,
        n_rho=n_rho,
        n_phi=n_phi,
        rho_cut_rad=rho_cut_rad,
    )
    ell = np.arange(int(lmax) + 1, dtype=np.float64)
    kern = j0(np.sqrt(ell * (ell + 1.0))[None, :] * grid.rho[:, None])  # (n_rho, lmax + 1)
    out = np.empty((grid.n, ell.size))
    for lo in range(0, grid.n, int(chunk)):
        sl = slice(lo, min(lo + int(chunk), grid.n))
        prof = np.mean(grid.beams(sl), axis=1) * grid.w_rho  # (k, n_rho)
        out[sl] = (prof @ kern) / prof.sum(axis=1)[:, None]
    return out


#: Largest azimuthal orders of a Gauss-Hermite b_lm kept below n_phi / 2 (aliasing margin).
ALIAS_MARGIN = 16


def harmonic_profiles(grid: PolarGrid, sl: slice, mmax: int) -> np.ndarray:
    """Azimuthal harmonics c_m(rho) w_rho of the draws ``sl``, over their integrals.

    Parameters
    ----------
    grid : PolarGrid
        The draws' grids (:func:`polar_grid`).
    sl : slice
        Which draws.
    mmax : int
        Largest m.

    Returns
    -------
    numpy.ndarray
        complex, shape (k, mmax + 1, n_rho): ``(1/n_phi) sum_phi B e^{-i m phi} w_rho``,
        each draw divided by its m = 0 sum (the plane integral over 2 pi), so that the
        mean over draws is the harmonics of the mean unit-integral beam.
    """
    if mmax > grid.phi.size // 2 - ALIAS_MARGIN and mmax > 0:
        raise WindowError(
            f"mmax = {mmax} needs more than {grid.phi.size} azimuths (n_phi >= 2 mmax + "
            f"{2 * ALIAS_MARGIN})"
        )
    f = np.fft.fft(grid.beams(sl), axis=1)[:, : mmax + 1, :] / grid.phi.size
    f = f * grid.w_rho
    return f / f[:, :1, :].real.sum(axis=2)[:, :, None]


def bessel_orders(mmax: int, x) -> np.ndarray:
    """J_0 ... J_mmax at x >= 0, all orders in one pass (instead of scipy's jv per order).

    Upward recurrence J_{m+1} = (2m / x) J_m - J_{m-1} from scipy's j0, j1 where x > mmax
    (stable for m < x); Miller's downward recurrence, normalised by
    J_0 + 2 sum J_2k = 1 and rescaled against overflow, where x <= mmax.

    Parameters
    ----------
    mmax : int
        Highest order.
    x : array_like
        Non-negative arguments.

    Returns
    -------
    numpy.ndarray, shape (mmax + 1,) + x.shape
    """
    from scipy.special import j0, j1

    x = np.asarray(x, dtype=np.float64)
    flat = x.ravel()
    out = np.zeros((mmax + 1, flat.size))
    up = flat > mmax
    xu = flat[up]
    out[0, up] = j0(xu)
    if mmax >= 1:
        out[1, up] = j1(xu)
    for m in range(1, mmax):
        out[m + 1, up] = (2.0 * m / xu) * out[m, up] - out[m - 1, up]
    low = ~up & (flat > 0.0)
    xl = flat[low]
    if xl.size:
        start = 2 * ((mmax + int(math.sqrt(160.0 * max(mmax, 1))) + 16) // 2)
        j_next, j_now = np.zeros_like(xl), np.full_like(xl, 1e-300)
        total = np.zeros_like(xl)
        stored = np.zeros((mmax + 1, xl.size))
        for m in range(start, 0, -1):
            j_prev = (2.0 * m / xl) * j_now - j_next  # J_{m-1}
            j_next, j_now = j_now, j_prev
            big = np.abs(j_now) > 1e250
            if np.any(big):
                scale = np.where(big, 1e-250, 1.0)
                j_now, j_next, total = j_now * scale, j_next * scale, total * scale
                stored *= scale
            if (m - 1) % 2 == 0 and m - 1 > 0:
                total += 2.0 * j_now
            if m - 1 <= mmax:
                stored[m - 1] = j_now
        total += j_now  # J_0
        out[:, low] = stored / total
    out[0, flat == 0.0] = 1.0
    return out.reshape((mmax + 1,) + x.shape)


def harmonic_transform(prof: np.ndarray, rho: np.ndarray, lmax: int) -> np.ndarray:
    """b_lm of azimuthal-harmonic profiles (:func:`harmonic_profiles`), flat sky.

    ``b_lm = (-1)^m sqrt((2l + 1) / (4 pi)) int c_m(rho) J_m(L rho) rho d rho`` over the
    m = 0 integral, L = sqrt(l (l + 1)): the small-angle form Y_lm ~ (-1)^m
    sqrt((2l + 1) / (4 pi)) J_m(L theta) e^{i m phi}. For an elliptical Gaussian it is
    :func:`beaminfer.beams.harmonics.elliptical_gaussian_blm` (the closed form is this
    transform done analytically); its m = 0 part is :func:`hermite_windows`.

    Parameters
    ----------
    prof : numpy.ndarray, shape (k, mmax + 1, n_rho)
        Normalised profiles.
    rho : numpy.ndarray, shape (n_rho,)
        Their radii.
    lmax : int
        Band limit.

    Returns
    -------
    numpy.ndarray
        complex128, shape (k, nalm): healpy ordering for (lmax, mmax), b_00 = 1 / sqrt(4 pi).
    """
    mmax = prof.shape[1] - 1
    ell = np.arange(int(lmax) + 1, dtype=np.float64)
    big_l = np.sqrt(ell * (ell + 1.0))
    norm = np.sqrt((2.0 * ell + 1.0) / (4.0 * np.pi))
    out = np.zeros((prof.shape[0], (mmax + 1) * (2 * lmax + 2 - mmax) // 2), dtype=np.complex128)
    kernels = bessel_orders(mmax, rho[:, None] * big_l[None, :])  # (mmax + 1, n_rho, lmax + 1)
    for m in range(mmax + 1):
        kern = kernels[m][:, m:]  # (n_rho, lmax + 1 - m)
        start = m * (2 * lmax + 1 - m) // 2 + m
        out[:, start : start + lmax + 1 - m] = (-1) ** m * norm[m:] * (prof[:, m, :] @ kern)
    out[:, : lmax + 1] = out[:, : lmax + 1].real  # m = 0 of a real beam
    return out
