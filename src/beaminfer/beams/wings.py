"""A radial wing profile added to the Gauss-Hermite beam (the ``hermite<n>w`` models).

The ``hermite<n>`` series multiplies the Gaussian envelope exp(-|w|^2/2): its wings are
tied to the core, and a sidelobe ring at |w| ~ 3-6 (the physical-optics beam's, at
40-80') needs orders far above 8. The ``hermite<n>w`` models add free radial wings in
the same whitened coordinates w (:func:`beaminfer.beams.shapelets.whitened`)::

    J(u) = exp(-|w|^2/2) (1 + sum a_ij h_i(w1) h_j(w2)) + sum_k c_k g_k(|w|),
    c_k = s_k b_k,   b_k ~ N(0, 1)   (natural parameters ``wing<k>``),
    s_k = WING_SD (rho_0 / rho_k)^WING_POWER,

g_k the uniform cubic B-splines of :data:`N_WINGS` = 5 functions on the knots
t_j = W_IN + j H (j = 0 ... N_WINGS + 3, from W_IN = 2 to W_OUT = 6, H = 0.5), centred
at rho_k = t_k + 2 H = 3, 3.5, 4, 4.5, 5:

    g_k(rho) = B((rho - t_k) / H),  B(t) = (4 - 6 s^2 + 3 s^3) / 6 for s = |t - 2| < 1,
               (2 - s)^3 / 6 for 1 <= s < 2, 0 otherwise.

Each g_k is C2, zero with zero first and second derivatives at both ends of its
support [t_k, t_k + 4 H]: nothing inside |w| = 2 (the peak and the core the Gaussian
part and the series describe are unchanged, exp(-2) = 13.5 % of the peak there) nor
beyond |w| = 6 (84' for the physical-optics beam's sigma of 14': its shoulder and ring
lie at 40-80', its power beyond 6 sigma is ~1e-5 of the peak and moves B_l^2 at l = 100
by ~0.06 %; knots to 8 were tried and only widen the low-l band, docs/window.md).
The profile is radial about the Gaussian part's centre, so it does not move the
centroid's first moment, only the beam's plane integral; it is elliptical on the sky
with the core's sigma_+, sigma_- and orientation.

Exact integrals (u = sigma expm(G/2) w, du = sigma^2 dw):

    int g_k(|w|) dw = 2 pi I_k,  I_k = int g_k(rho) rho d rho = H (t_k + 2 H),

since int B = 1 and int t B(t) dt = 2; the wing term adds 2 pi sigma_+ sigma_- sum c_k I_k
to the plane integral (:func:`plane_mass`).

Prior and parametrisation. c_k ~ N(0, s_k): s_0 = WING_SD = 10^(-25/10) = 3.2e-3 of
the Gaussian part's peak at rho_0 = 3, the -25 dB level (the physical-optics beam's
shoulder carries ~1 % of the power over ~13 000 arcmin^2, a mean level near -30 dB,
3e-3 at 3.5 sigma: the prior allows that, of either sign: the ring may lie above or below
what the series puts there), falling as rho_k^-3 (WING_POWER): a function's
contribution to the second moment <rho^2>, which sets B_l^2 ~ 1 - l^2 <rho^2> / 2 at low
l, is ~ c_k I_k rho_k^2 ~ c_k rho_k^3, so every function gets the same prior share of
the low-l window, and the envelope falls like the sidelobes of a tapered aperture
(theta^-3 or faster). The sampler sees the standardised b_k = c_k / s_k (non-centred):
an O(1) coordinate like the other natural parameters, so the least-squares MAP fit is
well scaled, the Laplace whitening of NUTS starts from a near-isotropic target, and
since J is linear in c_k (given the Gaussian part) the posterior in b_k is close to
Gaussian, without the funnel a hierarchical (learned) scale would bring.
"""

from __future__ import annotations

import math

import numpy as np

#: Inner end of the wing profile (whitened radius |w|).
W_IN = 2.0
#: Outer end of the wing profile.
W_OUT = 6.0
#: Number of radial functions.
N_WINGS = 5
#: Knot spacing.
H = (W_OUT - W_IN) / (N_WINGS + 3)
#: Prior sd of the first function's amplitude c_0, relative to the Gaussian part's peak (-25 dB).
WING_SD = 10.0 ** (-2.5)
#: The prior sd falls as (rho_0 / rho_k)^WING_POWER with the functions' centres rho_k.
WING_POWER = 3.0
#: Natural parameter names (the standardised amplitudes b_k = c_k / s_k).
NAMES = tuple(f"wing{k}" for k in range(N_WINGS))


def knots() -> list[float]:
    """Left ends t_k of the functions' supports [t_k, t_k + 4 H]."""
    return [W_IN + k * H for k in range(N_WINGS)]


def centres() -> list[float]:
    """Centres rho_k = t_k + 2 H of the functions (the splines are symmetric about them)."""
    return [t + 2.0 * H for t in knots()]


def prior_scales() -> list[float]:
    """s_k = WING_SD (rho_0 / rho_k)^WING_POWER: c_k = s_k b_k, b_k ~ N(0, 1)."""
    rho = centres()
    return [WING_SD * (rho[0] / r) ** WING_POWER for r in rho]


def radial_integrals() -> list[float]:
    """I_k = int g_k(rho) rho d rho = H (t_k + 2 H), exact."""
    return [H * (t + 2.0 * H) for t in knots()]


def names_in(params) -> tuple[str, ...]:
    """The wing parameter names present in a mapping (all or none of :data:`NAMES`)."""
    return tuple(k for k in NAMES if k in params)


def basis(rho, xp):
    """The cubic B-spline B((rho - t_k) / H) of each function k, a list of arrays.

    Parameters
    ----------
    rho : array_like
        Whitened radii |w| (>= 0).
    xp : module
        The array module (numpy or jax.numpy).

    Returns
    -------
    list
        g_0(rho), ..., g_{N_WINGS - 1}(rho).
    """
    out = []
    for t in knots():
        s = xp.abs((rho - t) / H - 2.0)
        inner = (4.0 - 6.0 * s**2 + 3.0 * s**3) / 6.0
        outer = (2.0 - xp.minimum(s, 2.0)) ** 3 / 6.0
        out.append(xp.where(s < 1.0, inner, outer))
    return out


def profile(w1, w2, params, xp):
    """The wing term sum_k c_k g_k(|w|) at whitened offsets (w1, w2).

    Parameters
    ----------
    w1, w2 : array_like
        Whitened offsets.
    params : mapping
        ``wing<k>`` -> b_k (scalars, or arrays broadcasting against ``w1``).
    xp : module
        The array module.

    Returns
    -------
    array
        The term, relative to the Gaussian part's peak (0 where |w| <= W_IN). The
        radius is taken from |w|^2 kept away from 0, so gradients stay finite at the
        centre.
    """
    return radial(w1**2 + w2**2, params, xp)


def radial(r2, params, xp):
    """The wing term sum_k c_k g_k(|w|) of the squared whitened radius r2 = |w|^2.

    Parameters
    ----------
    r2 : array_like
        |w|^2.
    params : mapping
        ``wing<k>`` -> b_k (broadcasting against ``r2``).
    xp : module
        The array module.

    Returns
    -------
    array
        As :func:`profile`.
    """
    rho = xp.sqrt(xp.where(r2 > W_IN**2, r2, W_IN**2))
    total = 0.0
    for name, s_k, g in zip(NAMES, prior_scales(), basis(rho, xp), strict=True):
        total = total + (s_k * params[name]) * g
    return total


def plane_mass(params) -> float:
    """sum_k c_k I_k: the wing term's plane integral over 2 pi sigma_+ sigma_-.

    Parameters
    ----------
    params : mapping
        ``wing<k>`` -> b_k (floats or arrays of draws).

    Returns
    -------
    float or numpy.ndarray
        0 without wing parameters.
    """
    names = names_in(params)
    if not names:
        return 0.0
    terms = zip(NAMES, prior_scales(), radial_integrals(), strict=True)
    return sum(s_k * params[k] * i_k for k, s_k, i_k in terms)


def polar_rule(nodes_per_interval: int = 4, n_phi: int = 32):
    """A quadrature rule in whitened polar coordinates over the wings' support.

    Gauss-Legendre with ``nodes_per_interval`` nodes on each knot interval of
    [W_IN, W_OUT] (the splines are cubic there: rho g_k is integrated exactly) and
    ``n_phi`` uniform azimuths.

    Parameters
    ----------
    nodes_per_interval : int
        Radial nodes per knot interval.
    n_phi : int
        Azimuths.

    Returns
    -------
    tuple of numpy.ndarray
        (w1, w2, weight) of the nodes: sum weight f(w) ~ int f(w) dw over the annulus.
    """
    x, wx = np.polynomial.legendre.leggauss(nodes_per_interval)
    edges = W_IN + H * np.arange(N_WINGS + 4)
    lo, hi = edges[:-1, None], edges[1:, None]
    rho = (0.5 * (hi - lo) * (x + 1.0) + lo).ravel()
    w_rho = (0.5 * (hi - lo) * wx).ravel() * rho
    phi = 2.0 * math.pi * np.arange(n_phi) / n_phi
    w1 = (rho[:, None] * np.cos(phi)[None, :]).ravel()
    w2 = (rho[:, None] * np.sin(phi)[None, :]).ravel()
    weight = np.repeat(w_rho * 2.0 * math.pi / n_phi, n_phi)
    return w1, w2, weight
