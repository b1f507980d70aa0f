"""The beam window function: closed form, brute-force transforms, bands, files, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import MODELS, simulate_one

from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError, OutputExistsError
from beaminfer.instrument.beams import GaussianBeam, sigma_pm_rad
from beaminfer.instrument.grid_beam import GridBeam
from beaminfer.products.window.compute import (
    beam_window,
    eigenmodes,
    gaussian_window,
    grid_window,
    sidelobe_draws,
    sky_sigmas,
    window_stats,
    with_sidelobes,
)
from beaminfer.products.window.output import OUTPUT_NAMES
from beaminfer.products.window.products import window_products, window_result


# -- the closed form against independent computations --------------------------------------------
def test_circular_gaussian_closed_form():
    """r = 1: B_l = exp(-l(l+1) sigma^2 / 2) to 1e-4 (relative) down to B_l = 1e-3."""
    sig = 14.01381 * RAD_PER_ARCMIN
    bl = gaussian_window(sig, sig, 2000)
    ell = np.arange(2001)
    ref = np.exp(-ell * (ell + 1) * sig**2 / 2)
    keep = ref >= 1e-3
    assert keep.sum() > 500
    np.testing.assert_allclose(bl[keep], ref[keep], rtol=1e-4, atol=0)


def test_circular_gaussian_grid_transform():
    """The ducc0 transform of a tabulated circular Gaussian (at the pole) matches it to 3e-4:
    the grid is in direction cosines (sin theta), the closed form flat (small angle), which
    differ by O(l^2 sigma^4) ~ 1.5e-4 at B_l = 1e-3."""
    sig = 14.01381 * RAD_PER_ARCMIN
    beam = GridBeam.elliptical_gaussian(sig, sig, 0.0, x_star=0.0, y_star=0.0)
    bl = grid_window(beam, 1500)
    ell = np.arange(1501)
    ref = np.exp(-ell * (ell + 1) * sig**2 / 2)
    keep = ref >= 1e-3
    np.testing.assert_allclose(bl[keep], ref[keep], rtol=3e-4, atol=0)


def _healpy_window(sp, sm, eps, lmax, nside):
    """Brute force: the beam on a HEALPix map centred at the pole, map2alm, m = 0 part."""
    import healpy as hp

    theta, phi = hp.pix2ang(nside, np.arange(hp.nside2npix(nside)))
    x, y = np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi)
    c, s = math.cos(eps), math.sin(eps)
    a, b = c * x + s * y, -s * x + c * y
    m = np.where(theta < math.pi / 2, np.exp(-0.5 * ((a / sp) ** 2 + (b / sm) ** 2)), 0.0)
    alm = hp.map2alm(m, lmax=lmax, mmax=0, iter=3)
    ell = np.arange(lmax + 1)
    return (alm.real / alm.real[0]) / np.sqrt(2 * ell + 1)


def test_elliptical_closed_form_matches_healpy_transform():
    """An elliptical beam (r = 1.5) vs healpy's transform of its map: to 3e-4 of B_0 down to
    B_l^2 = 1e-3, while a circular beam of the same sigma misses by far more."""
    sp, sm = sigma_pm_rad(30.0, 1.5)
    lmax = 600
    ref = _healpy_window(sp, sm, 0.3, lmax, 256)
    bl = gaussian_window(sp, sm, lmax)
    keep = ref**2 >= 1e-3
    assert keep.sum() > 300
    assert np.max(np.abs(bl[keep] - ref[keep])) < 3e-4
    circ = gaussian_window(30.0 * RAD_PER_ARCMIN, 30.0 * RAD_PER_ARCMIN, lmax)
    assert np.max(np.abs(circ[keep] - ref[keep])) > 30 * np.max(np.abs(bl[keep] - ref[keep]))


def test_offaxis_projection_matches_grid_transform():
    """At the paper's beam centre the sky beam is the direction-cosine one mapped to the
    tangent plane (area 1/z* larger); the closed form on the projected sigmas equals the
    exact transform of the tabulated off-axis beam."""
    sc = GaussianBeam(14.01381, 1.3, 30.0, DESIGN_X_STAR, DESIGN_Y_STAR)
    sp, sm = sky_sigmas(sc.sigma_arcmin, sc.r, sc.eps_deg, sc.x_star, sc.y_star)
    z = math.sqrt(1 - DESIGN_X_STAR**2 - DESIGN_Y_STAR**2)
    assert sp * sm / (sc.sigma_plus_rad * sc.sigma_minus_rad) == pytest.approx(1 / z, rel=1e-12)
    grid = GridBeam.elliptical_gaussian(
        sc.sigma_plus_rad,
        sc.sigma_minus_rad,
        math.radians(sc.eps_deg),
        x_star=sc.x_star,
        y_star=sc.y_star,
    )
    lmax = 1000
    closed, brute = beam_window(sc, lmax), beam_window(grid, lmax)
    keep = brute**2 >= 1e-3
    np.testing.assert_allclose(closed[keep], brute[keep], rtol=2e-4, atol=0)
    flat = gaussian_window(sc.sigma_plus_rad, sc.sigma_minus_rad, lmax)
    assert np.max(np.abs(flat[keep] / brute[keep] - 1)) > 10 * np.max(
        np.abs(closed[keep] / brute[keep] - 1)
    )


def test_physical_optics_grid_window():
    """The physical-optics 30 GHz beam: a window that starts at 1, falls monotonically to
    1e-3 in B_l^2, and sits near the window of its main-lobe Gaussian fit."""
    from beaminfer.instrument.grid_beam import gaussian_fit
    from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam

    beam = physical_optics_beam(load_physical_optics(MODELS / "beams" / "realistic_30ghz.toml"))
    bl = grid_window(beam, 1200)
    assert bl[0] == pytest.approx(1.0, abs=1e-12)
    l_floor = int(np.nonzero(bl**2 <= 1e-3)[0][0])
    assert np.all(np.diff(bl[: l_floor + 1]) < 0)
    fit = gaussian_fit(beam)
    g = gaussian_window(fit.sigma_major_rad, fit.sigma_minor_rad, 1200)
    assert np.max(np.abs(bl[:l_floor] - g[:l_floor])) < 0.05


# -- sidelobes, bands, eigenmodes ----------------------------------------------------------------
def test_sidelobe_draws_and_window():
    f = sidelobe_draws(200_000, 0.025, 0.3, seed=1)
    assert f.min() >= 0 and f.max() < 1
    assert f.mean() == pytest.approx(0.025, rel=0.01)
    assert f.std() == pytest.approx(0.0075, rel=0.02)
    assert np.all(sidelobe_draws(5, 0.02, 0.0) == 0.02)
    bl = gaussian_window(np.full(3, 0.004), np.full(3, 0.003), 50)
    out = with_sidelobes(bl, [0.0, 0.02, 0.1])
    assert np.all(out[:, 0] == 1.0)
    np.testing.assert_allclose(out[:, 1:], bl[:, 1:] * np.array([[1.0], [0.98], [0.9]]))
    with pytest.raises(BeamInferError, match="sidelobe_fraction"):
        sidelobe_draws(5, 1.2, 0.1)


def test_eigenmodes_recover_constructed_covariance():
    """Draws B_l = base + 3 g1 v1 + 1 g2 v2: two modes, eigenvalues 9 and 1 (x 1e-6)."""
    rng = np.random.default_rng(0)
    ell = np.arange(301)
    v1 = np.sin(np.pi * ell / 300)
    v1 /= np.linalg.norm(v1)
    v2 = np.sin(2 * np.pi * ell / 300)
    v2 /= np.linalg.norm(v2)
    g = rng.standard_normal((40_000, 2))
    base = np.exp(-ell * (ell + 1) * 1e-4)
    draws = base + 1e-3 * (3 * g[:, :1] * v1 + g[:, 1:] * v2)
    w, share, v = eigenmodes(draws, 3)
    assert w[0] == pytest.approx(9e-6, rel=0.03) and w[1] == pytest.approx(1e-6, rel=0.03)
    assert share[:2].sum() == pytest.approx(1.0, abs=1e-9)
    assert abs(v[:, 0] @ v1) > 0.999 and abs(v[:, 1] @ v2) > 0.999
    assert v[np.argmax(np.abs(v[:, 0])), 0] > 0


def test_window_stats_bands_and_floor():
    sig = 14.0 * RAD_PER_ARCMIN * np.exp(0.002 * np.random.default_rng(1).standard_normal(4000))
    st = window_stats(gaussian_window(sig, sig, 1000))
    assert np.all(st.bl2["lo95"] <= st.bl2["lo68"]) and np.all(st.bl2["hi68"] <= st.bl2["hi95"])
    np.testing.assert_allclose(st.bl2["median"], st.bl["median"] ** 2, rtol=1e-10)
    assert st.bl2["median"][st.l_floor] <= 1e-3 < st.bl2["median"][st.l_floor - 1]
    # d ln B_l^2 = -2 L sigma^2 d ln sigma: the fractional error at l
    at = 500
    expect = 2 * at * (at + 1) * (14.0 * RAD_PER_ARCMIN) ** 2 * 0.002
    assert st.frac_err_bl2[at] == pytest.approx(expect, rel=0.05)
    # the user's lmax is the user's: short of the floor, l_floor is lmax, flagged
    short = window_stats(gaussian_window(sig, sig, 300))
    assert not short.floor_reached and short.l_floor == 300 and st.floor_reached


# -- a NUTS posterior of paper Jupiter I ---------------------------------------------------------
@pytest.fixture(scope="session")
def jupiter1_posterior(tmp_path_factory):
    """Paper Jupiter I (elliptical, r = 1.3) simulated and sampled: 2 chains x (200 + 300)."""
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.infer.sample import run_nuts, to_inference_data

    d = tmp_path_factory.mktemp("window_post")
    tods = simulate_one(MODELS / "paper_jupiter1_elliptical.toml", d)
    model = build_model(tods, "elliptical")
    res, info = run_nuts(
        model, chains=2, draws=300, warmup=200, seed=1, progress=False, map_result=fit_map(model)
    )
    idata = to_inference_data(model, res, info)
    path = write_posterior(idata, d / "posterior.nc")
    return path, tods[0], idata


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_coverage_paper_jupiter1(jupiter1_posterior):
    """The 95 % band covers the input beam's B_l^2 at every l up to B_l^2 = 1e-3."""
    path, _, _ = jupiter1_posterior
    res = window_result([path], lmax=1000)
    t = res.truth_check
    assert t["available"] and t["checked_up_to_l"] > 600
    assert t["outside_95"] == []
    assert res.n_draws == 600


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_products_files(jupiter1_posterior, tmp_path):
    import healpy as hp
    from astropy.io import fits

    from beaminfer.formats.files import sha256_file

    path, _, _ = jupiter1_posterior
    out = tmp_path / "w"
    paths = window_products([path], out, lmax=900, sidelobe_fraction=0.02, sidelobe_rel_error=0.3)
    assert [p.name for p in paths] == list(OUTPUT_NAMES) and all(p.is_file() for p in paths)
    sha = sha256_file(path)
    with fits.open(paths[0]) as hdul:
        assert hdul[1].columns.names == ["TEMPERATURE"]
        tab, hdr = hdul["BANDS"].data, hdul[1].header
        names = tab.columns.names
        assert names[:2] == ["L", "BL_MEDIAN"] and "FRAC_ERR_BL2" in names
        assert {"BL_LO68", "BL_HI95", "BL2_MEDIAN", "BL2_LO95", "BL_TRUE"} <= set(names)
        assert hdr["SHA1"] == sha and hdr["LMAX"] == 900 and hdr["FSL"] == 0.02
        np.testing.assert_array_equal(tab["L"], np.arange(901))
        bl_med = np.array(tab["BL_MEDIAN"])
    cls = hp.read_cl(str(paths[0]))
    assert cls.shape == (901,)
    np.testing.assert_allclose(cls, bl_med)
    assert bl_med[0] == 1.0 and bl_med[1] == pytest.approx(0.98, abs=1e-3)
    csv = paths[1].read_text()
    assert sha in csv and "beaminfer_version" in csv
    rows = [ln for ln in csv.splitlines() if not ln.startswith("#")]
    assert len(rows) == 902
    txt = paths[3].read_text()
    assert sha in txt and "variance_fraction" in txt
    np.testing.assert_allclose(np.loadtxt(paths[3])[:, 1], bl_med, rtol=1e-14)
    summary = json.loads(paths[4].read_text())
    assert summary["inputs"][0]["sha256"] == sha and summary["beaminfer_version"]
    assert summary["lmax"] == 900 and summary["n_draws"] == 600
    assert 600 < summary["l_bl2_floor"] < 700
    assert summary["settings"]["sidelobe_fraction"] == 0.02
    assert sum(summary["eigenmodes"]["variance_fraction"]) <= 1 + 1e-9
    assert any("f_sl = 0" in n for n in summary["notes"])
    with pytest.raises(OutputExistsError):
        window_products([path], out, lmax=900)
    assert window_products([path], out, lmax=900, force=True)[0] == paths[0]


def test_cli(jupiter1_posterior, tmp_path, capsys):
    from beaminfer.cli import main

    path, tod, _ = jupiter1_posterior
    assert main(["window", str(path), "--lmax", "800", "--out", str(tmp_path / "c")]) == 0
    assert "window.json" in capsys.readouterr().out
    assert main(["window", str(tod), "--lmax", "800", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip()
    assert "a TOD, not a posterior" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_cli_lmax_below_the_floor_is_written_with_one_warning(jupiter1_posterior, tmp_path, capsys):
    """The user's lmax is the user's: --lmax 600 on the 30 GHz Jupiter posterior (median
    B_l^2 reaches 1e-3 only near l = 650) writes B_l to 600, exit 0, one warning line."""
    import healpy as hp

    from beaminfer.cli import main

    path, _, _ = jupiter1_posterior
    out = tmp_path / "short"
    assert main(["window", str(path), "--lmax", "600", "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "warning" in err[0] and "lmax = 600" in err[0]
    assert "still above" in err[0]
    bl = hp.read_cl(str(out / "window.fits"))
    assert bl.shape == (601,) and bl[0] == 1.0 and bl[600] ** 2 > 1e-3
    summary = json.loads((out / "window.json").read_text())
    assert summary["l_bl2_floor"] is None and summary["bl2_floor_reached"] is False
    assert summary["lmax"] == 600
    # above the floor: no warning
    assert main(["window", str(path), "--lmax", "800", "--out", str(tmp_path / "ok")]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("tod", "a TOD, not a posterior"),
        ("no_sigma", "no sigma_arcmin"),
        ("no_eps", "no r and eps_deg"),
        ("lmax_1", "lmax must be an integer >= 2"),
        ("missing", "not found"),
    ],
)
def test_bad_input_writes_nothing(jupiter1_posterior, tmp_path, case, match):
    from beaminfer.formats.posterior import write_posterior

    path, tod, idata = jupiter1_posterior
    lmax = {"lmax_1": 1}.get(case, 1000)
    src = {"tod": tod, "missing": tmp_path / "nope.nc"}.get(case, path)
    if case in ("no_sigma", "no_eps"):
        drop = ["sigma_arcmin"] if case == "no_sigma" else ["eps_deg"]
        bad = idata.copy()
        bad.posterior = bad.posterior.drop_vars(drop)
        src = write_posterior(bad, tmp_path / f"{case}.nc")
    out = tmp_path / "out"
    with pytest.raises(BeamInferError, match=match) as exc:
        window_products([src], out, lmax=lmax)
    assert "\n" not in str(exc.value)
    assert not out.exists()


def test_circular_posterior_is_r_one(jupiter1_posterior, tmp_path):
    """A circular model's posterior (sigma only): r = 1, eps = 0."""
    from beaminfer.formats.posterior import write_posterior

    _, _, idata = jupiter1_posterior
    circ = idata.copy()
    circ.posterior = circ.posterior.drop_vars(["r", "eps_deg", "g1", "g2"])
    circ.posterior.attrs["model"] = "circular"
    p = write_posterior(circ, tmp_path / "circ.nc")
    res = window_result([p], lmax=1000)
    sig = np.median(idata.posterior["sigma_arcmin"].values) * RAD_PER_ARCMIN
    z = math.sqrt(1 - DESIGN_X_STAR**2 - DESIGN_Y_STAR**2)
    ref = np.exp(-np.arange(1001) * np.arange(1, 1002) * sig**2 / (2 * z))
    assert np.max(np.abs(res.stats.bl["median"] / ref - 1)[:700]) < 1e-3


def test_gauss_hermite_posterior_is_windowed_with_its_series(tmp_path):
    """A hermite posterior is not windowed as its Gaussian part (the closed form): its series
    changes B_l (tests/products/test_window_hermite.py checks the transform itself)."""
    import arviz as az

    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(0)
    post = {
        "sigma_arcmin": rng.normal(14.0, 0.01, (2, 50)),
        "r": rng.normal(1.3, 0.002, (2, 50)),
        "eps_deg": rng.normal(0.0, 0.2, (2, 50)),
        "a30": rng.normal(0.05, 0.001, (2, 50)),
        "a21": rng.normal(0.0, 0.001, (2, 50)),
        "a12": rng.normal(0.0, 0.001, (2, 50)),
        "a03": rng.normal(0.0, 0.001, (2, 50)),
    }
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs["model"] = "hermite3"
    path = write_posterior(idata, tmp_path / "posterior_hermite3.nc")
    res = window_result([path], lmax=800)
    assert res.settings["model"] == "hermite3"
    sp, sm = sky_sigmas(14.0, 1.3, 0.0, DESIGN_X_STAR, DESIGN_Y_STAR)
    gauss = gaussian_window(sp, sm, 800)
    assert np.max(np.abs(res.stats.bl["median"] / gauss - 1)[:600]) > 1e-3
