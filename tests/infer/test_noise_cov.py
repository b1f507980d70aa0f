"""The correlated-noise likelihood blocks against dense numpy/scipy and finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from beaminfer.infer import noise_cov as nc

FS, T, N = 72.0, 60.0, 120
LAM = nc.ou_rates(FS, 1e-5)
PHASE_T = 0.4 + np.arange(40) / FS


def _cov(sigma, fk, slope):
    return nc.ring_covariance(
        PHASE_T, sigma, fk, slope, lam=LAM, sample_rate_hz=FS, n_circles=N, period_s=T
    )


def test_loglike_equals_dense_multivariate_normal():
    cov = np.asarray(_cov(0.17, 0.1, 1.3))
    r = np.random.default_rng(0).multivariate_normal(np.zeros(cov.shape[0]), cov)
    chol = nc.cholesky(cov)
    want = stats.multivariate_normal(np.zeros(r.size), cov).logpdf(r)
    assert abs(float(nc.gaussian_loglike(jnp.asarray(r), chol)) - want) < 1e-8 * abs(want)
    w = np.asarray(nc.whiten(chol, jnp.asarray(r)))
    np.testing.assert_allclose(w @ w, r @ np.linalg.solve(cov, r), rtol=1e-9)
    np.testing.assert_allclose(float(nc.log_det(chol)), np.linalg.slogdet(cov)[1], rtol=1e-10)


def test_offset_marginal_equals_dense_with_offset_covariance():
    cov = np.asarray(_cov(0.17, 0.05, 1.0))
    s2 = 0.3**2
    r = np.random.default_rng(1).normal(0.5, 0.2, cov.shape[0])
    got = float(nc.offset_marginal_loglike(jnp.asarray(r), nc.cholesky(cov), s2))
    dense = cov + s2 * np.ones_like(cov)
    want = stats.multivariate_normal(np.zeros(r.size), dense).logpdf(r)
    assert abs(got - want) < 1e-8 * abs(want)


def test_white_limit_is_diagonal():
    cov = np.asarray(_cov(0.17, 0.0, 1.0))
    np.testing.assert_allclose(cov, 0.17**2 * np.eye(PHASE_T.size), atol=1e-15)


def test_gradient_matches_finite_differences():
    r = jnp.asarray(np.random.default_rng(2).normal(0.0, 0.3, PHASE_T.size))

    def f(p):
        ln_sigma, ln_fk, slope = p
        chol = nc.cholesky(_cov(jnp.exp(ln_sigma), jnp.exp(ln_fk), slope))
        return nc.offset_marginal_loglike(r, chol, 0.1) + nc.gaussian_loglike(r, chol)

    p0 = jnp.array([np.log(0.2), np.log(0.08), 1.1])
    g = np.asarray(jax.grad(f)(p0))
    h = 1e-5
    fd = [(float(f(p0.at[i].add(h))) - float(f(p0.at[i].add(-h)))) / (2 * h) for i in range(3)]
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)
    # and in the residuals
    cov = np.asarray(_cov(0.2, 0.08, 1.1))
    gr = np.asarray(jax.grad(lambda x: nc.gaussian_loglike(x, nc.cholesky(cov)))(r))
    np.testing.assert_allclose(gr, -np.linalg.solve(cov, np.asarray(r)), rtol=1e-7)
