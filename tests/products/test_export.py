"""beaminfer export: b_lm (healpy alm FITS), beam maps (HEALPix, GRASP) and the beam record."""

from __future__ import annotations

import json

import arviz as az
import healpy as hp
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


def _hermite_posterior(tmp_path, *, draws=100, seed=0, wing=None):
    """A narrow hermite4 posterior at the pole: one coefficient set drawn from the prior
    (with ``wing``, a hermite4w posterior whose wing amplitudes are all ``wing``)."""
    from beaminfer.beams import shapelets, wings
    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(seed)
    shape = (2, draws)
    post = {
        "sigma_arcmin": 30.0 + 1e-4 * rng.standard_normal(shape),
        "r": 1.15 + 1e-6 * rng.standard_normal(shape),
        "eps_deg": 30.0 + 1e-4 * rng.standard_normal(shape),
    }
    coeffs = {k: rng.normal(0.0, shapelets.prior_sd(k)) for k in shapelets.coefficient_names(4)}
    for k, a in coeffs.items():
        post[k] = a + 1e-7 * rng.standard_normal(shape)
    model = "hermite4"
    if wing is not None:
        model = "hermite4w"
        for k in wings.NAMES:
            post[k] = wing + 1e-7 * rng.standard_normal(shape)
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(model=model, x_star_nominal=0.0, y_star_nominal=0.0)
    return write_posterior(idata, tmp_path / f"posterior_{model}.nc"), coeffs


def _hermite_model(u1, u2, sigma_arcmin, r, eps_deg, coeffs):
    """The hermite4 response written out: exp(-|w|^2/2) (1 + sum a_ij h_i(w1) h_j(w2)),
    w = sigma^-1 expm(-G/2) u, G = ln r [[cos 2e, sin 2e], [sin 2e, -cos 2e]]."""
    from math import factorial

    from numpy.polynomial.hermite import hermval
    from scipy.linalg import expm

    e = np.deg2rad(eps_deg)
    g = np.log(r) * np.array([[np.cos(2 * e), np.sin(2 * e)], [np.sin(2 * e), -np.cos(2 * e)]])
    a = expm(-g / 2) / (sigma_arcmin * RAD_PER_ARCMIN)
    w1, w2 = a[0, 0] * u1 + a[0, 1] * u2, a[1, 0] * u1 + a[1, 1] * u2

    def h(k, x):
        return hermval(x, [0] * k + [1]) / np.sqrt(2.0**k * factorial(k))

    series = 1.0 + sum(c * h(int(k[1]), w1) * h(int(k[2]), w2) for k, c in coeffs.items())
    return np.exp(-0.5 * (w1**2 + w2**2)) * series


def test_gauss_hermite_harmonics_are_the_closed_form_at_zero_and_the_exact_transform():
    """The flat-sky J_m transform of a Gauss-Hermite beam: with every a_ij = 0 it is the
    elliptical Gaussian closed form (phases included); with prior-sized a_ij, centred on its
    centroid at the pole, it is ducc0's exact transform of the beam within 1e-4 of the
    largest |b_lm| at every m (odd m included); its m = 0 part is hermite_windows."""
    from beaminfer.beams import shapelets
    from beaminfer.beams.harmonics import blm_from_offsets, elliptical_gaussian_blm
    from beaminfer.products.window.compute import shape_coordinates, sky_ellipse
    from beaminfer.products.window.hermite import (
        centroid_offsets,
        harmonic_profiles,
        harmonic_transform,
        hermite_windows,
        polar_grid,
    )

    lmax, mmax, sig, r, eps, x0, y0 = 1000, 12, 15.0, 1.3, 20.0, -0.055, 0.073
    g1, g2 = shape_coordinates(r, eps)
    names = shapelets.coefficient_names(4)
    grid = polar_grid([sig], g1, g2, {k: [0.0] for k in names}, 4, lmax, x_star=x0, y_star=y0)
    ours = harmonic_transform(harmonic_profiles(grid, slice(0, 1), mmax), grid.rho, lmax)[0]
    sp, sm, psi = sky_ellipse(sig, r, eps, x0, y0)
    closed = elliptical_gaussian_blm(sp, sm, psi, lmax, mmax)
    np.testing.assert_allclose(ours, closed, rtol=0, atol=1e-12)

    rng = np.random.default_rng(1)
    coeffs = {k: np.array([rng.normal(0, shapelets.prior_sd(k))]) for k in names}
    grid = polar_grid([sig], g1, g2, coeffs, 4, lmax)
    ours = harmonic_transform(harmonic_profiles(grid, slice(0, 1), mmax), grid.rho, lmax)[0]
    d = centroid_offsets([sig], g1, g2, coeffs, 4)[0]
    flat = {k: float(v[0]) for k, v in coeffs.items()}
    exact = blm_from_offsets(
        lambda u, v: _hermite_model(u + d[0], v + d[1], sig, r, eps, flat),
        lmax,
        mmax,
        theta_max_rad=12 * sig * np.sqrt(r) * RAD_PER_ARCMIN,
    )
    top = np.max(np.abs(exact))
    for m in range(mmax + 1):
        i = hp.Alm.getidx(lmax, np.arange(m, lmax + 1), m)
        assert np.max(np.abs(ours[i] - exact[i])) < 1e-4 * top, m
    odd = hp.Alm.getidx(lmax, np.arange(1, lmax + 1), 1)
    assert np.max(np.abs(exact[odd])) > 1e-2 * top  # the odd modes are really there
    ell = np.arange(lmax + 1)
    m0 = ours[: lmax + 1].real * np.sqrt(4 * np.pi / (2 * ell + 1))
    np.testing.assert_allclose(m0, hermite_windows([sig], g1, g2, coeffs, 4, lmax)[0], atol=1e-12)


def test_gauss_hermite_export_m0_is_the_window_and_the_map_is_the_model(tmp_path):
    """beaminfer export of a hermite4 posterior: healpy reads the b_lm; their m = 0 part
    equals window.fits to 1e-6; a map synthesised from them at the pole matches the model
    on the plane (written out here, its centroid at the pole) within 1e-3 of the peak
    inside -20 dB; the record's centroid is the beam's, the GRASP grid says what it clipped."""
    from beaminfer.products.export.products import export_products
    from beaminfer.products.window.products import window_products

    lmax, nside = 800, 1024
    path, coeffs = _hermite_posterior(tmp_path, draws=20)
    window_products([path], tmp_path / "run", lmax=lmax)
    paths = export_products(
        tmp_path / "run" / "export", run_dir=tmp_path / "run", n_draws=3, nside=nside
    )
    blm, mmax = hp.read_alm(str(paths[0]), return_mmax=True)
    assert mmax >= 4 and blm.size == hp.Alm.getsize(lmax, mmax)
    ell = np.arange(lmax + 1)
    bl = blm[hp.Alm.getidx(lmax, ell, 0)].real * np.sqrt(4 * np.pi / (2 * ell + 1))
    window = hp.read_cl(str(tmp_path / "run" / "window.fits"))
    assert np.max(np.abs(bl - window)) < 1e-6
    from astropy.io import fits

    from beaminfer.products.window.compute import shape_coordinates
    from beaminfer.products.window.hermite import hermite_windows
    from beaminfer.products.window.read import read_window_draws

    with fits.open(paths[1]) as hdul:
        idx = [h.header["DRAWIDX"] for h in hdul[1:]]
        assert hdul[1].header["BEAMMOD"] == "hermite4"
    draws = hp.read_alm(str(paths[1]), hdu=(1, 2, 3))
    got = draws[:, hp.Alm.getidx(lmax, ell, 0)].real * np.sqrt(4 * np.pi / (2 * ell + 1))
    wd = read_window_draws([str(path)])
    g1, g2 = shape_coordinates(wd.r[idx], wd.eps_deg[idx])
    each = {k: v[idx] for k, v in wd.coeffs.items()}
    want = hermite_windows(wd.sigma_arcmin[idx], g1, g2, each, 4, lmax)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)

    # the model on the plane, centred on its centroid (found here numerically)
    u = np.linspace(-1.0, 1.0, 801) * 0.08
    uu, vv = np.meshgrid(u, u, indexing="ij")
    jj = _hermite_model(uu, vv, 30.0, 1.15, 30.0, coeffs)
    mass = jj.sum()
    cx, cy = (jj * uu).sum() / mass, (jj * vv).sum() / mass
    area = mass * (u[1] - u[0]) ** 2
    pix = hp.query_disc(nside, (0.0, 0.0, 1.0), 0.06)
    theta, phi = hp.pix2ang(nside, pix)
    x, y = np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi)
    model = _hermite_model(x + cx, y + cy, 30.0, 1.15, 30.0, coeffs) / area
    peak = model.max()
    inside = model > 0.01 * peak
    assert inside.sum() > 500
    synth = hp.alm2map(blm, nside, lmax=lmax, mmax=mmax)[pix]
    assert np.max(np.abs(synth[inside] - model[inside])) < 1e-3 * peak
    beam_map = hp.read_map(str(paths[2]), partial=True)[pix]  # the exact sphere model
    assert np.max(np.abs(beam_map[inside] - model[inside])) < 1e-4 * peak
    js = json.loads(paths[4].read_text())
    assert js["parameters"]["x_star"]["mean"] == pytest.approx(cx, abs=1e-9)
    assert js["parameters"]["y_star"]["mean"] == pytest.approx(cy, abs=1e-9)
    assert js["grasp_clipped_min_of_peak"] <= 0.0


def test_gauss_hermite_wing_export_m0_is_the_window_and_the_map_the_blm(tmp_path):
    """A hermite4w posterior (radial wings): m = 0 of the mean b_lm is the mean of the
    draws' windows (draw_windows, what window.fits takes the median of) to 1e-12; the map
    synthesised from them matches the exported HEALPix model within 1e-3 of the peak inside
    -20 dB (the wing term is in both)."""
    from beaminfer.products.export.products import export_products
    from beaminfer.products.window.compute import draw_windows
    from beaminfer.products.window.read import read_window_draws

    lmax, nside = 800, 1024
    path, _ = _hermite_posterior(tmp_path, draws=10, wing=0.5)
    paths = export_products(tmp_path / "e", posteriors=[path], lmax=lmax, n_draws=2, nside=nside)
    blm, mmax = hp.read_alm(str(paths[0]), return_mmax=True)
    ell = np.arange(lmax + 1)
    bl = blm[hp.Alm.getidx(lmax, ell, 0)].real * np.sqrt(4 * np.pi / (2 * ell + 1))
    windows = draw_windows(read_window_draws([str(path)]), lmax)
    np.testing.assert_allclose(bl, windows.mean(axis=0), rtol=0, atol=1e-12)
    beam = hp.read_map(str(paths[2]), partial=True)
    seen = np.flatnonzero(beam != hp.UNSEEN)
    peak = beam[seen].max()
    inside = seen[beam[seen] > 0.01 * peak]
    synth = hp.alm2map(blm, nside, lmax=lmax, mmax=mmax)
    assert np.max(np.abs(synth[inside] - beam[inside])) < 1e-3 * peak
    assert json.loads(paths[4].read_text())["inputs"][0]["model"] == "hermite4w"
