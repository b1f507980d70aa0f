"""beaminfer export: b_lm (healpy alm FITS), beam maps (HEALPix, GRASP) and the beam record."""

from __future__ import annotations

import json

import arviz as az
import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN

FWHM_PER_SIGMA = np.sqrt(8.0 * np.log(2.0))


def _posterior(tmp_path, *, sigma=20.0, sd=0.3, r_mean=None, r_sd=0.02, draws=300, seed=0):
    """An Eq. 1 posterior at the pole: circular (r_mean None) or elliptical, 2 chains."""
    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(seed)
    post = {"sigma_arcmin": rng.normal(sigma, sd, (2, draws))}
    model = "circular"
    if r_mean is not None:
        model = "elliptical"
        post["r"] = 1.0 + np.abs(rng.normal(r_mean - 1.0, r_sd, (2, draws)))
        post["eps_deg"] = rng.normal(30.0, 150.0 * r_sd, (2, draws))
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(model=model, x_star_nominal=0.0, y_star_nominal=0.0)
    return write_posterior(idata, tmp_path / f"posterior_{model}.nc"), idata


def test_closed_form_blm_is_the_exact_transform_and_the_levels_formula():
    """elliptical_gaussian_blm against ducc0's transform of the direction-cosine Gaussian
    (phases included: psi is the major axis from x_B towards y_B) and against Planck
    LevelS's gaussbeampol formula (litebird_sim's gauss_beam_to_alm), written out here."""
    from scipy.special import iv

    from beaminfer.beams.harmonics import elliptical_gaussian_blm, gaussian_blm, gaussian_mmax

    lmax, sig, r, eps = 500, 20.0, 1.3, 30.0
    sp, sm = sig * RAD_PER_ARCMIN * np.sqrt(r), sig * RAD_PER_ARCMIN / np.sqrt(r)
    mmax = gaussian_mmax(sp, sm, lmax)
    assert mmax % 2 == 0 and 6 <= mmax <= lmax and gaussian_mmax(sp, sp, lmax) == 0
    ours = elliptical_gaussian_blm(sp, sm, np.deg2rad(eps), lmax, mmax)
    exact = gaussian_blm(sig, lmax, mmax, r=r, eps_deg=eps)
    assert np.max(np.abs(ours - exact)) < 1e-4 * np.max(np.abs(exact))
    # LevelS: fwhm = sqrt(fwhm_max fwhm_min), ellipticity = fwhm_max / fwhm_min
    fwhm, ell_ratio, psi = FWHM_PER_SIGMA * np.sqrt(sp * sm), sp / sm, np.deg2rad(eps)
    e2 = 1.0 - 1.0 / ell_ratio**2
    sx2 = fwhm**2 * ell_ratio / (8.0 * np.log(2.0))
    ref = np.zeros_like(ours)
    for ell in range(lmax + 1):
        tmp = ell * (ell + 1) * sx2
        for m in range(0, min(ell, mmax) + 1, 2):
            i = m * (2 * lmax + 1 - m) // 2 + ell
            ref[i] = np.sqrt((2 * ell + 1) / (4 * np.pi)) * np.exp(-0.5 * tmp * (1 - e2 / 2))
            ref[i] *= iv(m // 2, 0.25 * tmp * e2) * np.exp(-1j * m * psi)
    np.testing.assert_allclose(ours, ref, rtol=1e-10, atol=1e-14)


def test_export_blm_read_by_healpy_and_m0_is_the_window(tmp_path):
    """healpy.read_alm reads blm_mean.fits and blm_draws.fits; the m = 0 part of the mean
    beam equals window.fits to 1e-6 (a posterior narrow enough that the window's median is
    its mean); each exported draw's m = 0 part is that draw's window B_l."""
    import healpy as hp

    from beaminfer.products.export.products import export_products
    from beaminfer.products.window.compute import gaussian_window, sky_sigmas
    from beaminfer.products.window.products import window_products

    lmax = 600
    path, idata = _posterior(tmp_path, sd=0.001, r_mean=1.15, r_sd=1e-5)
    window_products([path], tmp_path / "run", lmax=lmax)
    paths = export_products(tmp_path / "run" / "export", run_dir=tmp_path / "run", n_draws=7)
    blm, mmax = hp.read_alm(str(paths[0]), return_mmax=True)
    assert mmax >= 2 and blm.size == hp.Alm.getsize(lmax, mmax)
    ell = np.arange(lmax + 1)
    bl = blm[hp.Alm.getidx(lmax, ell, 0)].real * np.sqrt(4 * np.pi / (2 * ell + 1))
    window = hp.read_cl(str(tmp_path / "run" / "window.fits"))
    assert bl[0] == pytest.approx(1.0, abs=1e-15)
    assert np.max(np.abs(bl - window)) < 1e-6
    from astropy.io import fits

    with fits.open(paths[1]) as hdul:
        idx = [h.header["DRAWIDX"] for h in hdul[1:]]
        h = hdul[1].header
        assert h["MAX-LPOL"] == lmax and h["MAX-MPOL"] == mmax and h["POLAR"] is False
        assert h["PSI0"] == "x_B" and h["SHA1"] and h["BEAMMOD"] == "elliptical"
    assert len(idx) == 7 and len(set(idx)) == 7
    draws = hp.read_alm(str(paths[1]), hdu=tuple(range(1, 8)))
    post = idata.posterior
    sig, r, eps = (post[k].values.reshape(-1)[idx] for k in ("sigma_arcmin", "r", "eps_deg"))
    want = gaussian_window(*sky_sigmas(sig, r, eps, 0.0, 0.0), lmax)
    got = draws[:, hp.Alm.getidx(lmax, ell, 0)].real * np.sqrt(4 * np.pi / (2 * ell + 1))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_map_from_the_blm_matches_the_beam_model_and_the_maps(tmp_path):
    """A map synthesised from blm_mean at the beam's pole matches the beam model within
    1e-3 of the peak inside -20 dB; beam_map_healpix.fits is that model (checked against
    Eq. 1 written out here) and beam_map.grd reads back as a GridBeam of the same beam."""
    import healpy as hp

    from beaminfer.instrument.grid_beam import GridBeam
    from beaminfer.products.export.products import export_products

    path, idata = _posterior(tmp_path, r_mean=1.15, draws=200)
    paths = export_products(tmp_path / "e", posteriors=[path], lmax=1000, n_draws=3, nside=1024)
    beam = hp.read_map(str(paths[2]), partial=True)
    seen = np.flatnonzero(beam != hp.UNSEEN)
    peak = beam[seen].max()
    blm, mmax = hp.read_alm(str(paths[0]), return_mmax=True)
    synth = hp.alm2map(blm, 1024, lmax=1000, mmax=mmax)
    inside = seen[beam[seen] > 0.01 * peak]
    assert inside.size > 500
    assert np.max(np.abs(synth[inside] - beam[inside])) < 1e-3 * peak
    # Eq. 1 at the pole, each draw over its plane integral 2 pi sigma^2
    post = idata.posterior
    sig, r, eps = (post[k].values.reshape(-1) for k in ("sigma_arcmin", "r", "eps_deg"))
    theta, phi = hp.pix2ang(1024, inside)
    x, y = np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi)
    s = sig[:, None] * RAD_PER_ARCMIN
    sp, sm, e = s * np.sqrt(r[:, None]), s / np.sqrt(r[:, None]), np.deg2rad(eps[:, None])
    a, b = np.cos(e) * x + np.sin(e) * y, -np.sin(e) * x + np.cos(e) * y
    model = np.mean(np.exp(-0.5 * ((a / sp) ** 2 + (b / sm) ** 2)) / (2 * np.pi * s**2), axis=0)
    assert np.max(np.abs(model - beam[inside])) < 1e-4 * peak
    grid = GridBeam.from_grasp(paths[3])
    du = np.linspace(-1.0, 1.0, 9) * 20 * RAD_PER_ARCMIN
    uu, vv = np.meshgrid(du, du, indexing="ij")
    a, b = (
        np.cos(e) * uu.ravel() + np.sin(e) * vv.ravel(),
        -np.sin(e) * uu.ravel() + np.cos(e) * vv.ravel(),
    )
    plane = np.mean(np.exp(-0.5 * ((a / sp) ** 2 + (b / sm) ** 2)) / s**2, axis=0)
    np.testing.assert_allclose(
        grid.response_offset(uu.ravel(), vv.ravel()), plane / plane.max(), atol=2e-3
    )


def test_beam_record_fields_and_statistics(tmp_path):
    """beam_record.json: every instrument-database field with mean, sd, 68/95 % intervals;
    the FWHM, ellipticity and psi are the posterior's (at the pole, no projection)."""
    from beaminfer.products.export.products import export_products

    path, idata = _posterior(tmp_path, r_mean=1.2)
    paths = export_products(tmp_path / "e", posteriors=[path], lmax=400, n_draws=2)
    js = json.loads(paths[4].read_text())
    assert js["beaminfer_version"] and js["inputs"][0]["sha256"]
    assert js["lmax"] == 400 and "psi" in js["conventions"]["frame"]
    par = js["parameters"]
    want = {
        "fwhm_arcmin", "fwhm_major_arcmin", "fwhm_minor_arcmin", "ellipticity", "r",
        "eps_deg", "psi_rad", "solid_angle_sr", "x_star", "y_star",
    }  # fmt: skip
    assert set(par) == want
    for rec in par.values():
        assert {"mean", "sd", "median", "ci68", "ci95", "unit", "definition"} <= set(rec)
        assert rec["ci95"][0] <= rec["ci68"][0] <= rec["median"] <= rec["ci68"][1] <= rec["ci95"][1]
    post = idata.posterior
    sig, r, eps = (post[k].values.reshape(-1) for k in ("sigma_arcmin", "r", "eps_deg"))
    fwhm = FWHM_PER_SIGMA * sig
    assert par["fwhm_arcmin"]["mean"] == pytest.approx(np.mean(fwhm), rel=1e-9)
    assert par["fwhm_arcmin"]["sd"] == pytest.approx(np.std(fwhm, ddof=1), rel=1e-6)
    assert par["ellipticity"]["mean"] == pytest.approx(np.mean(r), rel=1e-9)
    assert par["psi_rad"]["mean"] == pytest.approx(np.deg2rad(np.mean(eps)), abs=1e-9)
    assert par["eps_deg"]["ci95"] == pytest.approx(list(np.quantile(eps, [0.025, 0.975])))
    omega = 2 * np.pi * (sig * RAD_PER_ARCMIN) ** 2
    assert par["solid_angle_sr"]["mean"] == pytest.approx(np.mean(omega), rel=1e-4)


def test_cli_export_run_dir_and_errors(tmp_path, capsys):
    """beaminfer export RUN_DIR writes the five files into RUN_DIR/export; a folder
    without window.json, a changed posterior and existing outputs are refused (one line)."""
    from beaminfer.cli import main
    from beaminfer.products.window.products import window_products

    path, _ = _posterior(tmp_path)
    run = tmp_path / "run"
    window_products([path], run, lmax=500)
    assert main(["export", str(run), "--draws", "5"]) == 0
    out = capsys.readouterr().out
    assert out.count("wrote ") == 5 and (run / "export" / "beam_record.json").is_file()
    assert main(["export", str(run), "--draws", "5"]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "nothing")]) == 2
    assert "no window.json" in capsys.readouterr().err
    path.write_bytes(path.read_bytes() + b"\0")
    assert main(["export", str(run), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "changed since window.json" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_gauss_hermite_posteriors_are_refused_with_the_way_out():
    """b_lm of Gauss-Hermite beams are not exported (yet): the error says so."""
    from types import SimpleNamespace

    from beaminfer.products.export.compute import ExportError, sky_beams

    with pytest.raises(ExportError, match="Gauss-Hermite order-4.*beaminfer window"):
        sky_beams(SimpleNamespace(order=4))
