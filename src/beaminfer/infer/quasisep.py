"""O(N) Gaussian likelihood of a sum of OU processes plus white noise (celerite, real terms).

Every-circle data are raw-rate samples at sorted times t_1 < ... < t_N (gaps of any
length). Their noise covariance, white plus the sum-of-OU 1/f kernel of
:mod:`beaminfer.instrument.noise_psd`, is

    K_nm = d_n [n == m] + sum_j a_j exp(-c_j |t_n - t_m|),

a semiseparable matrix of rank J (the number of OU components). Following
Foreman-Mackey, Agol, Ambikasaran & Angus (2017, AJ 154, 220: celerite, Sect. 5.2,
real terms only) with the preconditioned generators U_nj = a_j, V_nj = 1 and
phi_nj = exp(-c_j (t_n - t_{n-1})), K = L diag(D) L^T with L unit lower triangular,
L_nm = sum_j a_j (prod_{k=m+1}^{n} phi_kj) W_mj (n > m), and

    S_1 = 0,   S_n = phi_n phi_n^T o [S_{n-1} + D_{n-1} W_{n-1} W_{n-1}^T]   (J x J),
    D_n = d_n + sum_j a_j - a^T S_n a,
    W_n = (1 - S_n a) / D_n.

This factorisation costs O(N J^2) and is done once for fixed noise parameters
(:func:`factor`). With it, the forward substitution z = L^-1 y is O(N J):

    f_1 = 0,   f_n = phi_n o (f_{n-1} + W_{n-1} z_{n-1}),   z_n = y_n - a^T f_n,

the product y = L e the same recursion with e in place of z, and L^-T, L^T the same
two run backwards in time. Then

    ln N(y | 0, K) = -1/2 sum_n z_n^2 / D_n - 1/2 sum_n ln D_n - N/2 ln 2 pi.

The whitened residuals z_n / sqrt(D_n) are the Kalman-filter innovations divided by
their standard deviation: unit-variance and uncorrelated under the model, so their sum
of squares is the chi2 of the correlated likelihood. A draw of the noise is
y = L (sqrt(D) xi), xi ~ N(0, I) (:func:`apply_lower`).

Implementation. The recursions are the compiled C++ loops of celerite2
(Foreman-Mackey et al.; its numpy driver: ``factor``, ``solve_lower``,
``solve_upper``, ``matmul_lower``, ``matmul_upper``), about 0.1-0.5 us per sample
where a ``jax.lax.scan`` step costs 2-4 us. The factor (t, c, U, W) stays in numpy,
held by a registry under an integer key (:func:`register`); the traced programs carry
only that key (a scalar array), never the N x J arrays, so one compiled program serves
every factor of the same length. The four products are one linear JAX primitive,
:data:`series_linear_p` (parameter ``op``), run through ``jax.pure_callback`` and
given its rules: JVP (linear: the same product of the tangent), transpose
(``solve_lower`` <-> ``solve_upper``, ``matmul_lower`` <-> ``matmul_upper``) and
batching (the batch becomes extra right-hand sides of one call). So ``jax.grad``,
``jax.jacfwd``, ``jax.hessian`` and ``jax.vmap`` all work in the data ``y``; the noise
parameters are fixed numbers (the factor is not differentiated).

Components so fast that exp(-c_j dt) is below ``1e-17`` for the smallest positive
gap dt correlate no two distinct samples to double precision: :func:`fold_fast` adds
their variance to the white part, which leaves K unchanged to rounding and shortens J.
"""

from __future__ import annotations

import itertools
import math
import secrets
import weakref
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from celerite2 import driver
from jax.extend.core import Primitive
from jax.interpreters import ad, batching, mlir

from beaminfer.errors import BeamInferError

#: exp(-c dt) below which a component is folded into the white part (e^-39 ~ 1e-17).
FOLD_EXPONENT = 39.0

#: the products of :data:`series_linear_p` and their transposes
TRANSPOSE = {
    "solve_lower": "solve_upper",
    "solve_upper": "solve_lower",
    "matmul_lower": "matmul_upper",
    "matmul_upper": "matmul_lower",
}


def fold_fast(t_s, white_var, amps, rates):
    """Fold the components that correlate no two distinct samples into the white part.

    Parameters
    ----------
    t_s : array, shape (N,)
        Sorted sample times (s).
    white_var : float or array, shape (N,)
        White variance per sample.
    amps, rates : array, shape (J,)
        OU variances a_j and rates c_j (1/s).

    Returns
    -------
    tuple
        ``(white_var, amps, rates)`` (numpy) with the components whose
        c_j dt_min > :data:`FOLD_EXPONENT` moved into ``white_var``.
    """
    t = np.asarray(t_s, dtype=float)
    gaps = np.diff(t)
    gaps = gaps[gaps > 0]
    dt_min = float(gaps.min()) if gaps.size else np.inf
    amps, rates = np.asarray(amps, dtype=float), np.asarray(rates, dtype=float)
    fast = rates * dt_min > FOLD_EXPONENT
    return np.asarray(white_var) + amps[fast].sum(), amps[~fast], rates[~fast]


def dense_covariance(t_s, white_var, amps, rates):
    """The dense K (N x N) of the module docstring, for checks on small series.

    Parameters
    ----------
    t_s : array, shape (N,)
        Sample times (s).
    white_var : float or array, shape (N,)
        White variance per sample d_n.
    amps, rates : array, shape (J,)
        a_j and c_j.

    Returns
    -------
    numpy.ndarray, shape (N, N)
        K.
    """
    t = np.asarray(t_s, dtype=float)
    tau = np.abs(t[:, None] - t[None, :])
    k = np.exp(-tau[..., None] * np.asarray(rates)) @ np.asarray(amps)
    return k + np.diag(np.broadcast_to(np.asarray(white_var, dtype=float), t.shape))


@dataclass(frozen=True)
class Factor:
    """K = L diag(D) L^T of one series (numpy): the celerite2 driver's arrays.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sorted sample times (s).
    c : ndarray, shape (J,)
        OU rates (1/s).
    u : ndarray, shape (N, J)
        The generator U_nj = a_j.
    w : ndarray, shape (N, J)
        W of the module docstring.
    d : ndarray, shape (N,)
        D of the module docstring.
    """

    t: np.ndarray
    c: np.ndarray
    u: np.ndarray
    w: np.ndarray
    d: np.ndarray

    @property
    def n_components(self) -> int:
        """J, the OU components kept."""
        return int(self.c.size)

    def apply(self, y: np.ndarray, op: str) -> np.ndarray:
        """One of the four products of :data:`TRANSPOSE` on y (N,) or (N, k), numpy.

        Parameters
        ----------
        y : ndarray
            Right-hand side(s), time order.
        op : str
            ``solve_lower`` (L^-1 y), ``solve_upper`` (L^-T y), ``matmul_lower``
            (L y) or ``matmul_upper`` (L^T y).

        Returns
        -------
        ndarray
            The product, the shape of ``y``.
        """
        y = np.asarray(y, dtype=np.float64)
        if y.shape[0] != self.t.size:
            raise BeamInferError(
                f"celerite product of {y.shape[0]} samples with a factor of {self.t.size}"
            )
        rhs = np.ascontiguousarray(y.reshape(y.shape[0], -1))
        out = getattr(driver, op)(self.t, self.c, self.u, self.w, rhs, np.zeros_like(rhs))
        if op.startswith("matmul"):  # the driver returns the strictly triangular part
            out = out + rhs
        return out.reshape(y.shape)


def factor(t_s, white_var, amps, rates) -> Factor:
    """The semiseparable factorisation K = L diag(D) L^T (module docstring), O(N J^2).

    Parameters
    ----------
    t_s : array, shape (N,)
        Sorted sample times (s).
    white_var : float or array, shape (N,)
        White variance per sample d_n.
    amps, rates : array, shape (J,)
        a_j and c_j.

    Returns
    -------
    Factor
        The factor (numpy arrays).

    Raises
    ------
    BeamInferError
        The times are not sorted, or K is not positive definite to double precision.
    """
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    if np.any(np.diff(t) < 0):
        raise BeamInferError("the celerite factorisation needs the samples in time order")
    a = np.ascontiguousarray(amps, dtype=np.float64)
    c = np.ascontiguousarray(rates, dtype=np.float64)
    n, n_j = t.size, a.size
    diag = np.broadcast_to(np.asarray(white_var, dtype=np.float64), (n,)) + a.sum()
    u = np.ascontiguousarray(np.broadcast_to(a, (n, n_j)))
    d, w = np.array(diag), np.ones((n, n_j))
    try:
        d, w = driver.factor(t, c, np.array(diag), u, np.ones((n, n_j)), d, w)
    except Exception as exc:  # celerite2's LinAlgError: D_n <= 0 somewhere
        raise BeamInferError(
            f"the correlated noise covariance is not positive definite ({exc})"
        ) from exc
    return Factor(t=t, c=c, u=u, w=w, d=d)


_REGISTRY: dict[int, Factor] = {}
# a random start per process: a key carried into another process (a pickled model) finds
# no factor there rather than another model's
_KEYS = itertools.count(1 + secrets.randbelow(2**30))


def register(fac: Factor) -> jax.Array:
    """Hold ``fac`` under a new integer key; return the key as a scalar JAX array.

    The factor is released when that key array is garbage collected (nothing that
    could pass it to a program is left), so keep the returned array itself (in the
    model's arrays), not a copy.

    Parameters
    ----------
    fac : Factor
        The factor.

    Returns
    -------
    jax.Array
        The key (int32 scalar), the argument of :func:`solve_lower` and the others.
    """
    key = next(_KEYS)
    _REGISTRY[key] = fac
    token = jnp.asarray(key, dtype=jnp.int32)
    weakref.finalize(token, _REGISTRY.pop, key, None)
    return token


def lookup(key) -> Factor:
    """The factor registered under ``key`` (an int or the array of :func:`register`).

    Parameters
    ----------
    key : int or array
        The key.

    Returns
    -------
    Factor
        The factor.

    Raises
    ------
    BeamInferError
        No factor is held under that key (its model was released).
    """
    k = int(np.asarray(key).reshape(-1)[0])
    try:
        return _REGISTRY[k]
    except KeyError:
        raise BeamInferError(
            f"no celerite factor is held under key {k} (its model was released)"
        ) from None


# -- the linear primitive ----------------------------------------------------------------

series_linear_p = Primitive("beaminfer_series_linear")


def _series_linear(key, y, *, op):
    return lookup(key).apply(np.asarray(y), op)


def _abstract(key, y, *, op):
    return jax.core.ShapedArray(y.shape, y.dtype)


def _lowering(key, y, *, op):
    def host(k, v):
        return _series_linear(k, v, op=op).astype(np.float64, copy=False)

    return jax.pure_callback(host, jax.ShapeDtypeStruct(y.shape, y.dtype), key, y)


def _jvp(primals, tangents, *, op):
    key, y = primals
    y_dot = ad.instantiate_zeros(tangents[1])
    return series_linear_p.bind(key, y, op=op), series_linear_p.bind(key, y_dot, op=op)


def _transpose(cotangent, key, y, *, op):
    if ad.is_undefined_primal(key):
        raise BeamInferError("the celerite product is not linear in its factor key")
    if type(cotangent) is ad.Zero:
        return None, ad.Zero(y.aval)
    return None, series_linear_p.bind(key, cotangent, op=TRANSPOSE[op])


def _batch(args, dims, *, op):
    key, y = args
    key_dim, y_dim = dims
    if key_dim is not None:
        raise BeamInferError("the celerite products batch over right-hand sides, not factors")
    if y_dim is None:
        return series_linear_p.bind(key, y, op=op), None
    moved = jnp.moveaxis(y, y_dim, -1)  # (N, [k,] B): the batch as extra columns
    out = series_linear_p.bind(key, moved.reshape(moved.shape[0], -1), op=op)
    return out.reshape(moved.shape), moved.ndim - 1


series_linear_p.def_impl(_series_linear)
series_linear_p.def_abstract_eval(_abstract)
mlir.register_lowering(series_linear_p, mlir.lower_fun(_lowering, multiple_results=False))
ad.primitive_jvps[series_linear_p] = _jvp
ad.primitive_transposes[series_linear_p] = _transpose
batching.primitive_batchers[series_linear_p] = _batch


def linear(key, y, op: str):
    """One of the products of :data:`TRANSPOSE` as a differentiable JAX function.

    Parameters
    ----------
    key : array
        The factor's key (:func:`register`).
    y : array, shape (N,) or (N, k)
        Right-hand side(s), time order.
    op : str
        ``solve_lower``, ``solve_upper``, ``matmul_lower`` or ``matmul_upper``.

    Returns
    -------
    jax.Array
        The product, the shape of ``y``.
    """
    if op not in TRANSPOSE:
        raise BeamInferError(f"unknown celerite product {op!r} (one of {sorted(TRANSPOSE)})")
    return series_linear_p.bind(jnp.asarray(key), jnp.asarray(y, dtype=jnp.float64), op=op)


def solve_lower(key, y):
    """z = L^-1 y, O(N J) (module docstring); linear in y.

    Parameters
    ----------
    key : array
        The factor's key (:func:`register`).
    y : array, shape (N,) or (N, k)
        Right-hand side(s), time order.

    Returns
    -------
    jax.Array
        z, the shape of ``y``.
    """
    return linear(key, y, "solve_lower")


def apply_lower(key, e):
    """y = L e, O(N J): with e = sqrt(D) xi, xi ~ N(0, 1), y ~ N(0, K).

    Parameters
    ----------
    key : array
        The factor's key (:func:`register`).
    e : array, shape (N,) or (N, k)
        The vector(s) multiplied, time order.

    Returns
    -------
    jax.Array
        L e, the shape of ``e``.
    """
    return linear(key, e, "matmul_lower")


def whiten(key, d, y):
    """Whitened residuals z_n / sqrt(D_n): unit variance and uncorrelated under K.

    Parameters
    ----------
    key : array
        The factor's key (:func:`register`).
    d : array, shape (N,)
        D of the factor.
    y : array, shape (N,) or (N, k)
        Residuals, time order.

    Returns
    -------
    jax.Array
        The whitened residuals; their sum of squares is y^T K^-1 y.
    """
    z = solve_lower(key, y)
    scale = jnp.sqrt(d)
    return z / (scale if z.ndim == 1 else scale[:, None])


def loglike_terms(key, d, y):
    """Per-sample terms of ln N(y | 0, K): -1/2 (z_n^2 / D_n + ln D_n + ln 2 pi).

    Their sum is the log-likelihood; a partial sum over the samples of one ring is
    ln p(that ring | every earlier sample) (the chain rule).

    Parameters
    ----------
    key : array
        The factor's key (:func:`register`).
    d : array, shape (N,)
        D of the factor.
    y : array, shape (N,)
        Residuals, time order.

    Returns
    -------
    jax.Array, shape (N,)
        The terms.
    """
    z = solve_lower(key, y)
    return -0.5 * (z * z / d + jnp.log(d) + math.log(2.0 * math.pi))


def loglike(key, d, y):
    """ln N(y | 0, K) in O(N J) (module docstring).

    Parameters
    ----------
    key : array
        The factor's key (:func:`register`).
    d : array, shape (N,)
        D of the factor.
    y : array, shape (N,)
        Residuals, time order.

    Returns
    -------
    jax.Array
        The log-likelihood (scalar).
    """
    return jnp.sum(loglike_terms(key, d, y))
