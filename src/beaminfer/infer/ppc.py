"""Posterior predictive check of a beam model: chi2 of replicated against observed data."""

from __future__ import annotations

import numpy as np

from beaminfer.errors import BeamInferError

#: Posterior draws the check uses.
PPC_DRAWS = 200


def posterior_vectors(model, posterior, n: int, seed: int) -> np.ndarray:
    """``n`` natural parameter vectors drawn (without replacement) from an ArviZ posterior.

    Parameters
    ----------
    model : BeamModel
        The model whose ``layout()`` names the natural parameters.
    posterior : xarray.Dataset
        The ``posterior`` group (``chain``, ``draw`` first).
    n : int
        Draws wanted (all of them when fewer).
    seed : int
        Seed of the choice.

    Returns
    -------
    ndarray, shape (min(n, chains * draws), n_params)
        The vectors, in the posterior's draw order.
    """
    names = [name for name, _ in model.layout()]
    missing = [k for k in names if k not in posterior]
    if missing:
        raise BeamInferError(f"posterior lacks the natural parameters {missing}")
    flat = {}
    for k in names:
        a = np.asarray(posterior[k].values)
        flat[k] = a.reshape(a.shape[0] * a.shape[1], -1)
    total = next(iter(flat.values())).shape[0]
    rng = np.random.default_rng([seed, 7])
    idx = np.sort(rng.choice(total, size=min(n, total), replace=False))
    return np.concatenate([flat[k][idx] for k in names], axis=1)


def ppc(model, posterior, *, n: int = PPC_DRAWS, seed: int = 0) -> dict:
    """Discrepancy posterior predictive check with chi2 (Gelman, Meng & Stern 1996).

    For each posterior draw theta_s: chi2_obs = sum((d - m(theta_s))^2 / sigma^2) and
    chi2_rep = the same for replicated data y = m(theta_s) + N(0, sigma^2);
    p = P(chi2_rep >= chi2_obs). With the correlated noise model both chi2 are on
    whitened residuals, |L^-1 (d - m)|^2, and the replicated noise is a correlated draw
    L z (:func:`noise_draws`).

    Parameters
    ----------
    model : BeamModel
        The model (``model_signal``, ``arrays`` with ``obs`` and ``sigma``, ``n_data``).
    posterior : xarray.Dataset
        The ``posterior`` group of its InferenceData.
    n : int
        Posterior draws used.
    seed : int
        Seed of the draw choice and of the replicated noise.

    Returns
    -------
    dict
        ``statistic``, ``n_draws``, ``n_data``, ``seed``, ``p_value``, the means and the
        per-draw ``chi2_obs`` and ``chi2_rep``.
    """
    import jax
    import jax.numpy as jnp

    vecs = posterior_vectors(model, posterior, n, seed)
    if getattr(model, "noise", "white") != "white":
        return _ppc_correlated(model, vecs, seed)
    sigmas = [a["sigma"] for a in model.arrays]
    obs = [np.asarray(a["obs"]) for a in model.arrays]
    signal = jax.jit(jax.vmap(model.model_signal))
    rng = np.random.default_rng([seed, 11])
    chi2_obs = np.zeros(len(vecs))
    chi2_rep = np.zeros(len(vecs))
    for start in range(0, len(vecs), 50):
        mods = signal(jnp.asarray(vecs[start : start + 50]))
        for m, d, s in zip(mods, obs, sigmas, strict=True):
            m = np.asarray(m)
            rep = m + rng.normal(0.0, s, m.shape)
            chi2_obs[start : start + len(m)] += np.sum((d - m) ** 2, axis=1) / s**2
            chi2_rep[start : start + len(m)] += np.sum((rep - m) ** 2, axis=1) / s**2
    return _record(model, vecs, seed, chi2_obs, chi2_rep)


def _record(model, vecs, seed, chi2_obs, chi2_rep) -> dict:
    statistic = "chi2 = sum((data - model(theta))^2 / sigma^2), theta a posterior draw"
    noise = getattr(model, "noise", "white")
    if noise != "white":
        statistic = "chi2 = |L^-1 (data - model(theta))|^2 (whitened), theta a posterior draw"
    return {
        "statistic": statistic,
        "noise_model": noise,
        "n_draws": len(vecs),
        "n_data": int(model.n_data),
        "seed": seed,
        "p_value": float(np.mean(chi2_rep >= chi2_obs)),
        "chi2_obs_mean": float(chi2_obs.mean()),
        "chi2_rep_mean": float(chi2_rep.mean()),
        "chi2_obs": chi2_obs.tolist(),
        "chi2_rep": chi2_rep.tolist(),
    }


def noise_draws(model, i: int, rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` draws of transit ``i``'s noise under the model's correlated noise: L z.

    Ring mode: per ring, L (the inverse of the precomputed L^-1) times z ~ N(0, I);
    every-circle mode: the celerite product L (sqrt(D) xi)
    (:func:`beaminfer.infer.noise_cov.series_draws`), in the data's order.

    Parameters
    ----------
    model : BeamModel
        A model with ``noise == "correlated"``.
    i : int
        The transit.
    rng : numpy.random.Generator
        The source of z.
    k : int
        Number of draws.

    Returns
    -------
    ndarray, shape (k, n)
        The noise draws (mK).
    """
    from beaminfer.infer import noise_cov

    arr = model.arrays[i]
    n = int(arr["obs"].shape[0])
    out = np.zeros((k, n))
    if "w_inv" in arr:
        w_inv, index = np.asarray(arr["w_inv"]), np.asarray(arr["w_index"])
        counts = np.asarray(arr["w_count"]).astype(int)
        for r, c in enumerate(counts):
            if c == 0:
                continue
            chol = np.linalg.inv(w_inv[r, :c, :c])
            out[:, index[r, :c]] = rng.standard_normal((k, c)) @ chol.T
        return out
    return noise_cov.series_draws(arr, rng, k)


def _ppc_correlated(model, vecs, seed: int) -> dict:
    """The check of :func:`ppc` with the correlated noise model."""
    import jax
    import jax.numpy as jnp

    signal = jax.jit(jax.vmap(model.model_signal))
    rng = np.random.default_rng([seed, 11])
    chi2_obs = np.zeros(len(vecs))
    chi2_rep = np.zeros(len(vecs))
    for i, arr in enumerate(model.arrays):
        white = jax.jit(
            jax.vmap(lambda r, a, i=i: model.whitened_residuals(i, a, r), in_axes=(0, None))
        )
        obs = np.asarray(arr["obs"])
        for start in range(0, len(vecs), 50):
            m = np.asarray(signal(jnp.asarray(vecs[start : start + 50]))[i])
            rep_noise = noise_draws(model, i, rng, len(m))
            w_obs = np.asarray(white(jnp.asarray(obs - m), arr))
            w_rep = np.asarray(white(jnp.asarray(rep_noise), arr))
            chi2_obs[start : start + len(m)] += np.sum(w_obs**2, axis=1)
            chi2_rep[start : start + len(m)] += np.sum(w_rep**2, axis=1)
    return _record(model, vecs, seed, chi2_obs, chi2_rep)
