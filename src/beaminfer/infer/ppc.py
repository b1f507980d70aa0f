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
    p = P(chi2_rep >= chi2_obs).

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
    return {
        "statistic": "chi2 = sum((data - model(theta))^2 / sigma^2), theta a posterior draw",
        "n_draws": len(vecs),
        "n_data": int(model.n_data),
        "seed": seed,
        "p_value": float(np.mean(chi2_rep >= chi2_obs)),
        "chi2_obs_mean": float(chi2_obs.mean()),
        "chi2_rep_mean": float(chi2_rep.mean()),
        "chi2_obs": chi2_obs.tolist(),
        "chi2_rep": chi2_rep.tolist(),
    }
