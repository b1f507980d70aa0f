"""Gauss-Hermite (shapelet) corrections to the elliptical Gaussian beam.

The ``hermite<n>`` beam models (n = 3 ...
:data:`~beaminfer.beams.registry.MAX_ORDER`) multiply the elliptical Gaussian of
Eq. 1 by a Gauss-Hermite series in the Gaussian's own whitened coordinates
``w = sigma^-1 expm(-G/2) u`` (``|w|^2 = q / sigma^2``, the Gaussian's
exponent: centred on the centroid and scaled by sigma_+ and sigma_-)::

    J(u) = exp(-|w|^2 / 2) * (1 + sum_{3 <= i + j <= n} a_ij h_i(w1) h_j(w2)),
    h_k(x) = H_k(x) / sqrt(2^k k!),

H_k the physicists' Hermite polynomials. With this normalisation the functions
``h_i h_j exp(-|w|^2/2)`` are orthonormal (up to the common factor pi) in the plane,
so ``a_ij`` is the mode's rms amplitude relative to the Gaussian, and the span of
each order i + j = k is carried into itself by a rotation with an orthogonal
matrix: the series in the principal axes and in ``w`` (the principal axes rotated
back by eps) are the same family with the same isotropic prior, and ``w`` stays
smooth at r = 1, where the principal axes are undefined.

Orders 0, 1 and 2 are left out of the sum: they are the Gaussian's own amplitude
(r_k), centroid (dx, dy) and width and shape (sigma, g1, g2), so those parameters keep
their meaning (the Gaussian part is the best-fitting Gaussian; the modes of order >= 3
are orthogonal to its derivatives) and the model of order n nests the elliptical
Gaussian (all a_ij = 0).

Prior: ``a_ij ~ N(0, tau_k)``, ``tau_k = TAU_3 * TAU_RATIO^(k - 3)`` for k = i + j:
a regularising prior that shrinks the higher modes.

The ``hermite<n>w`` models (:data:`~beaminfer.beams.registry.WING_KINDS`) add a free radial wing
profile ``sum c_k g_k(|w|)`` to the same beam (:mod:`beaminfer.beams.wings`); their parameters
are the coefficients and ``wing<k>``, and every function here that takes ``coeffs``
adds the wing term when the mapping holds the ``wing<k>`` names.
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.beams import wings
from beaminfer.beams.registry import MIN_ORDER, has_wings, order_of

#: Prior standard deviation of the order-3 coefficients.
TAU_3 = 0.1
#: Ratio of the prior standard deviations of successive orders.
TAU_RATIO = 0.5


def shape_names(kind: str) -> tuple[str, ...]:
    """The shape parameters beyond the Gaussian of a model kind: ``a<i><j>`` and ``wing<k>``.

    Parameters
    ----------
    kind : str
        A model name.

    Returns
    -------
    tuple of str
        :func:`coefficient_names` of its order, then :data:`beaminfer.beams.wings.NAMES`
        for a ``hermite<n>w`` kind (empty for a Gaussian model).
    """
    return coefficient_names(order_of(kind)) + (wings.NAMES if has_wings(kind) else ())


def shape_coefficients(source, order: int) -> dict:
    """The ``a<i><j>`` of an order and any ``wing<k>`` of a mapping, as a new dict.

    Parameters
    ----------
    source : mapping
        Draws or values by name.
    order : int
        The Gauss-Hermite order.

    Returns
    -------
    dict
        What the functions taking ``coeffs`` read.
    """
    names = coefficient_names(order) + wings.names_in(source)
    return {k: source[k] for k in names}


def modes(order: int) -> list[tuple[int, int]]:
    """The (i, j) of the series' modes, by order k = i + j, then i descending.

    Parameters
    ----------
    order : int
        The highest order n.

    Returns
    -------
    list of (int, int)
        Every (i, j) with 3 <= i + j <= n.
    """
    return [(k - j, j) for k in range(MIN_ORDER, order + 1) for j in range(k + 1)]


def coefficient_names(order: int) -> tuple[str, ...]:
    """Natural parameter names ``a<i><j>`` of the modes of :func:`modes`."""
    return tuple(f"a{i}{j}" for i, j in modes(order))


def mode_of(name: str) -> tuple[int, int]:
    """(i, j) of a coefficient name ``a<i><j>``."""
    return int(name[1]), int(name[2])


def prior_sd(name: str) -> float:
    """The prior standard deviation tau_k of a coefficient (k = i + j)."""
    i, j = mode_of(name)
    return TAU_3 * TAU_RATIO ** (i + j - MIN_ORDER)


def hermite_values(x, order: int) -> list:
    """Normalised Hermite polynomials h_0 ... h_order of x, h_k = H_k / sqrt(2^k k!).

    Parameters
    ----------
    x : array_like
        The argument (numpy or JAX array).
    order : int
        The highest degree.

    Returns
    -------
    list
        ``[h_0(x), ..., h_order(x)]``, by the three-term recurrence
        ``h_{k+1} = (sqrt(2) x h_k - sqrt(k) h_{k-1}) / sqrt(k + 1)``.
    """
    out = [x * 0.0 + 1.0, math.sqrt(2.0) * x]
    for k in range(1, order):
        out.append((math.sqrt(2.0) * x * out[k] - math.sqrt(k) * out[k - 1]) / math.sqrt(k + 1))
    return out[: order + 1]


def series(w1, w2, coeffs: dict, order: int):
    """The factor ``1 + sum a_ij h_i(w1) h_j(w2)`` at whitened offsets (w1, w2).

    Parameters
    ----------
    w1, w2 : array_like
        Whitened coordinates (:func:`whitened`).
    coeffs : dict
        ``a<i><j>`` -> coefficient (every name of :func:`coefficient_names`).
    order : int
        The highest order n.

    Returns
    -------
    array
        The multiplicative correction to the Gaussian.
    """
    h1 = hermite_values(w1, order)
    h2 = hermite_values(w2, order)
    total = 1.0
    for i, j in modes(order):
        total = total + coeffs[f"a{i}{j}"] * h1[i] * h2[j]
    return total


def whitened(u1, u2, sigma_rad, g1, g2, cosh_sinhc, xp):
    """Whitened offsets ``w = sigma^-1 expm(-G/2) u`` (so that ``|w|^2 = q / sigma^2``).

    Parameters
    ----------
    u1, u2 : array_like
        Offsets from the beam centre (rad).
    sigma_rad : float
        The Gaussian's sigma (rad).
    g1, g2 : float
        The shape coordinates (:mod:`beaminfer.infer.params`).
    cosh_sinhc : callable
        ``eta^2 -> (cosh eta, sinh(eta)/eta)``, smooth at 0.
    xp : module
        The array module.

    Returns
    -------
    tuple
        (w1, w2). expm(-G/2) = cosh(eta/2) I - sinh(eta/2)/eta G.
    """
    c, sh = cosh_sinhc((g1**2 + g2**2) / 4.0, xp)
    s = 0.5 * sh
    w1 = (c * u1 - s * (g1 * u1 + g2 * u2)) / sigma_rad
    w2 = (c * u2 - s * (g2 * u1 - g1 * u2)) / sigma_rad
    return w1, w2


def plane_integral_factor(coeffs: dict, order: int) -> float:
    """The beam's plane integral relative to the Gaussian part's, 2 pi sigma_+ sigma_-.

    The integral of ``h_k(x) exp(-x^2/2)`` over the line is
    ``sqrt(2 pi) k! / ((k/2)! sqrt(2^k k!))`` for even k (0 for odd k), so only the
    modes with i and j even change the solid angle.

    Parameters
    ----------
    coeffs : dict
        ``a<i><j>`` -> coefficient.
    order : int
        The highest order n.

    Returns
    -------
    float
        ``1 + sum a_ij m_i m_j`` with ``m_k`` the line integral above over sqrt(2 pi),
        plus the wing term's ``sum c_k I_k`` (:func:`beaminfer.beams.wings.plane_mass`)
        where ``coeffs`` has ``wing<k>``.
    """

    def m(k):
        if k % 2:
            return 0.0
        return math.factorial(k) / math.factorial(k // 2) / math.sqrt(2.0**k * math.factorial(k))

    total = 1.0 + sum(float(coeffs[f"a{i}{j}"]) * m(i) * m(j) for i, j in modes(order))
    if wings.names_in(coeffs):
        total = total + float(wings.plane_mass(coeffs))
    return total


#: Gauss-Hermite nodes per axis of :func:`sphere_solid_angle_sr` (exact for the plane
#: integral of any order <= 2 * 24 - 1; 1/z is smooth on the beam's scale).
SPHERE_NODES = 24


def unwhitened(w1, w2, sigma_rad, g1, g2):
    """Offsets ``u = sigma expm(G/2) w`` of whitened coordinates, the inverse of :func:`whitened`.

    Parameters
    ----------
    w1, w2 : array_like
        Whitened coordinates.
    sigma_rad, g1, g2 : array_like
        The Gaussian part (sigma in rad); arrays broadcast against ``w1``.

    Returns
    -------
    tuple of numpy.ndarray
        (u1, u2) in rad. expm(G/2) = cosh(eta/2) I + sinh(eta/2)/eta G, eta = |(g1, g2)|.
    """
    g1, g2 = np.asarray(g1, float), np.asarray(g2, float)
    eta = np.hypot(g1, g2)
    c = np.cosh(eta / 2.0)
    safe = np.where(eta > 1e-8, eta, 1.0)
    s = np.where(eta > 1e-8, np.sinh(safe / 2.0) / safe, 0.5)
    u1 = sigma_rad * (c * w1 + s * (g1 * w1 + g2 * w2))
    u2 = sigma_rad * (c * w2 + s * (g2 * w1 - g1 * w2))
    return u1, u2


def sphere_solid_angle_sr(sigma_rad, g1, g2, x_star, y_star, coeffs: dict, order: int, n=None):
    """Solid angle of the ``hermite<order>`` beam on the sphere and in the plane, per draw.

    The integral of J over the sphere is ``integral J(u) du / z`` with
    ``z = sqrt(1 - (x* + u1)^2 - (y* + u2)^2)``; in the whitened coordinates
    ``du = sigma^2 dw`` (expm(G/2) has determinant 1), so

        Omega = sigma^2 integral exp(-|w|^2/2) (1 + S(w)) / z(u(w)) dw,

    computed by an n x n Gauss-Hermite rule with weight exp(-w^2/2) on each axis,
    vectorised over draws. The plane integral (z = 1) is exact with this rule:
    ``2 pi sigma^2 plane_integral_factor``. ``J`` is the model's response as the
    likelihood uses it (its peak is not 1 unless all a_ij = 0), so r_k Omega is the
    planet's flux term. A wing profile (``wing<k>`` in ``coeffs``) adds
    ``sigma^2 sum c_k integral g_k(|w|) / z dw`` by the polar rule of
    :func:`beaminfer.beams.wings.polar_rule` (exact in the plane: 2 pi sigma^2 sum c_k I_k).

    Parameters
    ----------
    sigma_rad, g1, g2, x_star, y_star : array_like
        The Gaussian part per draw (sigma in rad, the centre in direction cosines).
    coeffs : dict
        ``a<i><j>`` -> coefficient per draw (every name of :func:`coefficient_names`).
    order : int
        The highest order n (0: the elliptical Gaussian).
    n : int, optional
        Nodes per axis (default :data:`SPHERE_NODES`).

    Returns
    -------
    tuple of numpy.ndarray
        (Omega on the sphere, Omega in the plane) in sr, broadcast shape of the inputs.
    """
    nodes, weights = np.polynomial.hermite_e.hermegauss(n or SPHERE_NODES)
    w1, w2 = (a.ravel() for a in np.meshgrid(nodes, nodes, indexing="ij"))
    wt = np.outer(weights, weights).ravel()
    params = [np.asarray(v, float) for v in (sigma_rad, g1, g2, x_star, y_star)]
    names = coefficient_names(order) + wings.names_in(coeffs)
    params += [np.asarray(coeffs[k], float) for k in names]
    shape = np.broadcast_shapes(*(p.shape for p in params))
    flat = [np.broadcast_to(p, shape).reshape(-1, 1) for p in params]
    sig, gg1, gg2, xs, ys = flat[:5]
    a = dict(zip(names, flat[5:], strict=True))
    u1, u2 = unwhitened(w1, w2, sig, gg1, gg2)
    j = series(w1, w2, a, order) * wt
    j = np.broadcast_to(j, u1.shape)
    z = np.sqrt(1.0 - (xs + u1) ** 2 - (ys + u2) ** 2)
    sphere = sig[:, 0] ** 2 * np.sum(j / z, axis=1)
    plane = sig[:, 0] ** 2 * np.sum(j, axis=1)
    if wings.names_in(a):
        v1, v2, vw = wings.polar_rule()
        g = wings.profile(v1, v2, a, np) * vw
        u1, u2 = unwhitened(v1, v2, sig, gg1, gg2)
        z = np.sqrt(1.0 - (xs + u1) ** 2 - (ys + u2) ** 2)
        sphere = sphere + sig[:, 0] ** 2 * np.sum(g / z, axis=1)
        plane = plane + 2.0 * math.pi * sig[:, 0] ** 2 * wings.plane_mass(a)[:, 0]
    return sphere.reshape(shape), plane.reshape(shape)
