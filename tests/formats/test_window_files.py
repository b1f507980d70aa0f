"""The window in the field's layouts: healpy read_cl, loadtxt, RIMO, eigenmodes, covariance."""

from __future__ import annotations

import json

import arviz as az
import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.formats.window_files import (
    WindowFileError,
    read_window_fits,
    read_window_text,
)
from beaminfer.products.window.products import window_products

FWHM_PER_SIGMA = np.sqrt(8.0 * np.log(2.0))


def _posterior(tmp_path, sigma_arcmin=20.0, sd=0.3, *, r_sd=0.0, draws=400, seed=0):
    """A circular (r_sd = 0) or elliptical beam posterior at the pole, 2 chains."""
    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(seed)
    sig = rng.normal(sigma_arcmin, sd, (2, draws))
    post = {"sigma_arcmin": sig}
    model = "circular"
    if r_sd:
        model = "elliptical"
        post["r"] = 1.0 + np.abs(rng.normal(0.1, r_sd, (2, draws)))
        post["eps_deg"] = rng.normal(30.0, 3.0, (2, draws))
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(model=model, x_star_nominal=0.0, y_star_nominal=0.0, seed=7)
    return write_posterior(idata, tmp_path / f"posterior_{model}.nc"), idata


def test_healpy_read_cl_is_the_median_window_and_gauss_beam(tmp_path):
    """healpy.read_cl gives B_l (B_0 = 1, lmax + 1 values) = healpy.gauss_beam at the fitted
    FWHM to 1e-4 for a circular Gaussian posterior; the RIMO extension holds the same BL."""
    import healpy as hp
    from astropy.io import fits

    path, idata = _posterior(tmp_path)
    lmax = 700
    window_products([path], tmp_path / "w", lmax=lmax, n_modes=3, seed=5)
    fits_path = tmp_path / "w" / "window.fits"
    bl = hp.read_cl(str(fits_path))
    assert bl.shape == (lmax + 1,) and bl[0] == 1.0
    sigma = np.median(idata.posterior["sigma_arcmin"].values) * RAD_PER_ARCMIN
    ref = hp.gauss_beam(FWHM_PER_SIGMA * sigma, lmax=lmax)
    assert np.max(np.abs(bl - ref)) < 1e-4
    with fits.open(fits_path) as hdul:
        names = [h.name for h in hdul]
        assert names[1] == "WINDOW" and "BANDS" in names
        rimo = [h for h in hdul if h.name.startswith("BEAMWF_")]
        assert len(rimo) == 1 and rimo[0].columns.names == ["BL"]
        np.testing.assert_array_equal(rimo[0].data["BL"], bl)
        h = hdul[1].header
        assert h["LMAX"] == lmax and h["LMIN"] == 0 and h["PIXWIN"] is False
        assert h["BLNORM"] == "B_0 = 1" and h["BEAMMOD"] == "circular"
        assert h["SEED"] == 5 and h["SEEDSAMP"] == 7 and h["BEAMINF"]
        assert hdul["EIGENMODES"].header["NMODES"] == 3
        assert hdul["EIGENMODES"].data.shape == (3, lmax + 1)
        assert hdul["COVARIANCE"].data.shape == (lmax + 1, lmax + 1)


def test_text_window_and_eigenmodes_reproduce_the_posterior_covariance(tmp_path):
    """np.loadtxt reads window.txt: the same B_l and dB_i as window.fits; B + sum a_i dB_i
    (a_i ~ N(0, 1)) has the covariance of the posterior's B_l draws (computed here in numpy
    from the sigma draws) within Monte Carlo error; COVARIANCE is that covariance."""
    path, idata = _posterior(tmp_path, sd=0.5)
    lmax = 600
    window_products([path], tmp_path / "w", lmax=lmax, n_modes=6)
    data = np.loadtxt(tmp_path / "w" / "window.txt")
    assert data.shape == (lmax + 1, 2 + 6)
    win = read_window_fits(tmp_path / "w" / "window.fits")
    np.testing.assert_array_equal(data[:, 0], np.arange(lmax + 1))
    np.testing.assert_allclose(data[:, 1], win.bl, rtol=1e-14, atol=0)
    np.testing.assert_allclose(data[:, 2:], win.modes, rtol=1e-11, atol=1e-300)
    # the posterior's own B_l draws, independently: exp(-l (l + 1) sigma^2 / 2)
    sig = idata.posterior["sigma_arcmin"].values.reshape(-1) * RAD_PER_ARCMIN
    ell = np.arange(lmax + 1)
    draws = np.exp(-0.5 * np.outer(sig**2, ell * (ell + 1)))
    cov = np.cov(draws, rowvar=False)
    scale = np.max(np.abs(cov))
    assert np.max(np.abs(win.covariance - cov)) < 1e-9 * scale
    a = np.random.default_rng(3).standard_normal((40000, 6))
    fake = data[:, 1] + a @ data[:, 2:].T
    got = np.cov(fake, rowvar=False)
    # MC error of a covariance element ~ sqrt(2 / n) of the scale: 0.7 %; allow 4 %
    assert np.max(np.abs(got - cov)) < 0.04 * scale
    assert np.max(np.abs(fake.mean(axis=0) - data[:, 1])) < 0.02 * np.sqrt(scale)
    ell_t, bl_t, modes_t, cards = read_window_text(tmp_path / "w" / "window.txt")
    assert cards["LMAX"] == str(lmax) and cards["PIXWIN"] == "F" and cards["NINPUT"] == "1"
    np.testing.assert_allclose(bl_t, win.bl, rtol=1e-14)


def test_lmax_below_the_floor_is_written_with_a_note(tmp_path):
    """beaminfer window --lmax 150 on a 20' beam (B_l^2 ~ 0.2 there): written to 150, the
    JSON says the floor is not reached."""
    path, _ = _posterior(tmp_path)
    paths = window_products([path], tmp_path / "w", lmax=150)
    js = json.loads(paths[-1].read_text())
    assert js["l_bl2_floor"] is None and js["bl2_floor_reached"] is False
    assert any("still above" in n for n in js["notes"])
    win = read_window_fits(paths[0])
    assert win.bl.shape == (151,) and win.meta.l_floor is None


def test_earlier_layout_is_read_and_junk_refused(tmp_path):
    """A window.fits of the earlier layout (L first) reads as its BL_MEDIAN; others refused."""
    from astropy.io import fits

    ell = np.arange(11)
    old = fits.BinTableHDU.from_columns(
        [
            fits.Column(name="L", format="K", array=ell),
            fits.Column(name="BL_MEDIAN", format="D", array=np.exp(-ell / 5)),
        ],
        name="WINDOW",
    )
    old.writeto(tmp_path / "old.fits")
    win = read_window_fits(tmp_path / "old.fits")
    np.testing.assert_allclose(win.bl, np.exp(-ell / 5))
    assert win.meta is None and list(win.bands) == ["L", "BL_MEDIAN"]
    junk = fits.BinTableHDU.from_columns([fits.Column(name="X", format="D", array=ell * 1.0)])
    junk.writeto(tmp_path / "junk.fits")
    with pytest.raises(WindowFileError, match="neither TEMPERATURE"):
        read_window_fits(tmp_path / "junk.fits")
    with pytest.raises(WindowFileError, match="no window file"):
        read_window_fits(tmp_path / "none.fits")
    (tmp_path / "bad.txt").write_text("# x\n1 0.5\n2 0.4\n")
    with pytest.raises(WindowFileError, match="ell = 0, 1, 2"):
        read_window_text(tmp_path / "bad.txt")
