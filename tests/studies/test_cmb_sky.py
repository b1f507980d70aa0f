"""Gaussian sky realisations against healpy and the input spectrum."""

import healpy as hp
import numpy as np
import pytest

from beaminfer.errors import BeamInferError
from beaminfer.studies.cmb.sky import nalm, realise_sky_alm


def test_realisation_has_the_input_spectrum():
    lmax = 300
    ell = np.arange(lmax + 1)
    cl = np.where(ell >= 2, 1.0 / (ell + 10.0) ** 2, 0.0)
    alm = realise_sky_alm(cl, lmax, seed=7)
    assert alm.shape == (hp.Alm.getsize(lmax),)
    assert np.all(alm[: lmax + 1].imag == 0.0)
    ratio = hp.alm2cl(alm)[2:] / cl[2:]
    # Each C_l estimate has variance 2 / (2l + 1); the mean over l of the ratio is ~1 to 0.3 %.
    sd = np.sqrt(np.sum(2.0 / (2 * ell[2:] + 1))) / ratio.size
    assert abs(ratio.mean() - 1.0) < 4 * sd
    # chi^2 of the per-l ratios.
    chi2 = np.sum((ratio - 1.0) ** 2 / (2.0 / (2 * ell[2:] + 1)))
    assert chi2 == pytest.approx(ratio.size, rel=0.25)


def test_seeded_and_nested():
    cl = np.ones(101)
    a = realise_sky_alm(cl, 100, seed=3)
    np.testing.assert_array_equal(a, realise_sky_alm(cl, 100, seed=3))
    assert not np.allclose(a, realise_sky_alm(cl, 100, seed=4))
    small = realise_sky_alm(cl, 40, seed=3)
    np.testing.assert_array_equal(small, hp.resize_alm(a, 100, 100, 40, 40))
    # No global-state side effect.
    state = np.random.get_state()  # noqa: NPY002 (checking the legacy global state)
    realise_sky_alm(cl, 50, seed=1)
    after = np.random.get_state()  # noqa: NPY002
    assert state[0] == after[0] and np.array_equal(state[1], after[1]) and state[2] == after[2]


def test_bad_input():
    with pytest.raises(BeamInferError, match="reaches l = 10"):
        realise_sky_alm(np.ones(11), 20, seed=1)
    with pytest.raises(BeamInferError, match="seed"):
        realise_sky_alm(np.ones(11), 10, seed=1.5)
    with pytest.raises(BeamInferError, match="non-negative"):
        realise_sky_alm(-np.ones(11), 10, seed=1)
    assert nalm(10, 10) == hp.Alm.getsize(10) and nalm(10, 3) == hp.Alm.getsize(10, 3)
