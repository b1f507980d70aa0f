"""The posterior predictive check on a model whose answer is known, without a simulation."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

from beaminfer.errors import BeamInferError
from beaminfer.infer.ppc import posterior_vectors, ppc


class _Constant:
    """A model of one transit: the signal is the parameter ``level`` at every sample."""

    def __init__(self, obs, sigma):
        self.arrays = [{"obs": np.asarray(obs, dtype=float), "sigma": sigma}]
        self.n_data = len(obs)

    def layout(self):
        return [("level", ())]

    def model_signal(self, vec):
        return [jnp.full(self.n_data, vec[0])]


def _posterior(values, chains=2):
    a = np.asarray(values, dtype=float).reshape(chains, -1)
    return xr.Dataset({"level": (("chain", "draw"), a)})


def test_data_equal_to_the_model_give_p_one():
    model = _Constant(np.full(50, 3.0), 0.5)
    res = ppc(model, _posterior(np.full(400, 3.0)), n=200, seed=1)
    assert res["n_draws"] == 200 and res["n_data"] == 50
    assert res["p_value"] == 1.0 and res["chi2_obs_mean"] == 0.0
    rep = np.asarray(res["chi2_rep"])
    # replicated noise is exactly Gaussian: chi2_rep ~ chi2(50), mean 50, sd 10
    assert abs(rep.mean() - 50) < 5 * 10 / np.sqrt(rep.size)


def test_data_far_from_the_model_give_p_zero():
    model = _Constant(np.full(50, 100.0), 0.5)
    res = ppc(model, _posterior(np.full(400, 3.0)), n=100, seed=2)
    assert res["p_value"] == 0.0
    assert res["chi2_obs_mean"] == pytest.approx(50 * (97.0 / 0.5) ** 2)


def test_draws_without_replacement_and_missing_parameters():
    post = _posterior(np.arange(20.0))
    vecs = posterior_vectors(_Constant([0.0], 1.0), post, 50, 0)
    assert vecs.shape == (20, 1) and sorted(vecs[:, 0]) == list(np.arange(20.0))
    with pytest.raises(BeamInferError, match="lacks the natural parameters"):
        posterior_vectors(_Constant([0.0], 1.0), post.rename({"level": "other"}), 5, 0)
