"""Direct beam-shape recovery (`beaminfer shape`, paper Sect. 3.2, Figs. 4-7)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest
import xarray as xr
from helpers import MODELS, simulate_one

from beaminfer.constants import ARCMIN_PER_RAD, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError, OutputExistsError, TODError
from beaminfer.formats.files import sha256_file
from beaminfer.products.shape import (
    ACCURACY_1DB_SNR,
    OUTPUT_NAMES,
    bin_map,
    make_shape,
    normalise_tod,
    shape_from_tods,
    write_shape,
)

REALISTIC = MODELS / "paper_realistic_alpha80.toml"


def run_shape(argv) -> int:
    from beaminfer.cli import shape as cli_shape

    p = argparse.ArgumentParser()
    cli_shape.add_parser(p.add_subparsers())
    args = p.parse_args(["shape", *map(str, argv)])
    return args.func(args)


def eq1(attrs, x, y):
    """The paper's Eq. 1 from the true parameters, written out independently."""
    s = attrs["true_sigma_arcmin"] * RAD_PER_ARCMIN
    r = attrs["true_r"]
    e = math.radians(attrs["true_eps_deg"])
    sp, sm = s * math.sqrt(r), s / math.sqrt(r)
    u, v = x - attrs["true_x_star"], y - attrs["true_y_star"]
    a = math.cos(e) * u + math.sin(e) * v
    b = -math.sin(e) * u + math.cos(e) * v
    return np.exp(-0.5 * (a**2 / sp**2 + b**2 / sm**2))


@pytest.fixture(scope="module")
def clean_tod(tmp_path_factory):
    """Jupiter I through the elliptical Gaussian of Table 1, (practically) without noise."""
    out = tmp_path_factory.mktemp("shape_clean")
    (path,) = simulate_one(
        MODELS / "paper_jupiter1_elliptical.toml", out, noise={"white_sigma_mk": 1e-9}
    )
    return path


@pytest.fixture(scope="module")
def realistic(tmp_path_factory, sim_dir):
    """The Sect. 3.2 transit, plus extra noise realisations: radiometer 2, transits 2-3."""
    out = tmp_path_factory.mktemp("shape_real")
    path = sim_dir / "realistic_alpha80" / "jupiter_1.nc"  # shared with test_realistic_sim
    if not path.exists():
        simulate_one(REALISTIC, path.parent)
    ds = xr.load_dataset(path, engine="h5netcdf")
    paths = {("t1", "r1"): path}
    from beaminfer.formats.tod import write_tod

    for k, (t, r) in enumerate([(t, r) for t in ("t1", "t2", "t3") for r in ("r1", "r2")]):
        if (t, r) in paths:
            continue
        rng = np.random.default_rng([99, k])
        new = ds.copy()
        noise = rng.normal(0.0, float(ds.attrs["noise_sigma_mk"]), ds.sizes["sample"])
        new["noise_mk"] = ("sample", noise)
        new["total_mk"] = ("sample", ds.signal_mk.values + noise)
        new.attrs["seed"] = 1000 + k
        paths[(t, r)] = write_tod(new, out / f"jupiter_{t}_{r}.nc")
    return paths


def test_noise_free_samples_invert_eq1(clean_tod):
    a = xr.open_dataset(clean_tod, engine="h5netcdf").attrs
    s = normalise_tod(clean_tod)
    # the peak fit is exact for a Gaussian: r_k and the centre are the true ones
    assert s.r_k_mk == pytest.approx(a["true_r_k_mk"], rel=1e-7)
    assert s.x0 == pytest.approx(a["true_x_star"], abs=1e-9)
    assert s.y0 == pytest.approx(a["true_y_star"], abs=1e-9)
    j = eq1(a, s.x0 + s.u_rad, s.y0 + s.v_rad)
    np.testing.assert_allclose(s.b, j, rtol=1e-6, atol=1e-9)


def test_noise_free_map_is_the_beam_within_pixelisation(clean_tod):
    a = xr.open_dataset(clean_tod, engine="h5netcdf").attrs
    s = normalise_tod(clean_tod)
    pix = 5.0
    m = bin_map([s], pix, 150.0)
    # independent binning: inverse-variance (w ~ sigma_b^-2) mean of Eq. 1 at the samples
    x, y = s.x0 + s.u_rad, s.y0 + s.v_rad
    w = s.sigma_b**-2.0
    edges = pix * (np.arange(m.u_arcmin.size + 1) - (m.u_arcmin.size / 2))
    uu, vv = s.u_rad * ARCMIN_PER_RAD, s.v_rad * ARCMIN_PER_RAD
    sw, _, _ = np.histogram2d(vv, uu, bins=[edges, edges], weights=w)
    swj, _, _ = np.histogram2d(vv, uu, bins=[edges, edges], weights=w * eq1(a, x, y))
    ok = sw > 0
    assert ok.sum() > 0.8 * ok.size
    np.testing.assert_array_equal(np.isfinite(m.value), ok)
    np.testing.assert_allclose(m.value[ok], swj[ok] / sw[ok], rtol=1e-6, atol=1e-9)
    # against the beam at the pixel centres: the error is bounded by the beam's gradient
    # and curvature over half a pixel diagonal
    gu, gv = np.meshgrid(m.u_arcmin, m.v_arcmin, indexing="xy")
    centre = eq1(a, s.x0 + gu * RAD_PER_ARCMIN, s.y0 + gv * RAD_PER_ARCMIN)
    sm = a["true_sigma_arcmin"] / math.sqrt(a["true_r"])
    h = pix / math.sqrt(2.0)
    bound = math.exp(-0.5) / sm * h + 0.5 * h**2 / sm**2
    err = np.abs(m.value - centre)[ok]
    assert err.max() < bound
    assert np.mean(err) < 0.1 * bound


def test_cli_products(clean_tod, tmp_path):
    from astropy.io import fits

    out = tmp_path / "out"
    assert run_shape([clean_tod, "--out", out, "--pixel-arcmin", 6]) == 0
    with fits.open(out / "shape_map.fits") as hd:
        beam, noise = hd["BEAM"].data, hd["NOISE"].data
        head = hd[0].header
        assert head["CDELT1"] == 6.0 and head["CUNIT1"] == "arcmin"
        assert beam.shape == noise.shape == hd["HITS"].data.shape
        # the centre pixel (CRPIX, 1-based) holds the peak; a 6' pixel averages the beam
        # to 1 - <u^2 + v^2> / (2 sigma^2) = 1 - 6 / (2 * 14^2) ~ 0.985
        c = int(head["CRPIX1"]) - 1
        assert beam[c, c] == np.nanmax(beam)
        assert 0.975 < beam[c, c] <= 1.0
        pos = beam > 0
        np.testing.assert_allclose(hd["BEAM_DB"].data[pos], 10 * np.log10(beam[pos]))
        assert np.all(np.isnan(hd["BEAM_DB"].data[~pos]))
    summ = json.loads((out / "shape_summary.json").read_text())
    assert summ["inputs"][0]["sha256"] == sha256_file(clean_tod)
    assert summ["inputs"][0]["normalisation"] == "peak"
    assert summ["snr1_level_db"] == pytest.approx(10 * math.log10(summ["median_noise_peak"]))
    assert (out / "shape_map.png").stat().st_size > 10_000
    with pytest.raises(OutputExistsError):
        run_shape([clean_tod, "--out", out])


def test_library_entry_point_without_argparse(clean_tod, tmp_path):
    from astropy.io import fits

    result = shape_from_tods([clean_tod], pixel_arcmin=6.0, half_width_arcmin=60.0)
    m = bin_map([normalise_tod(clean_tod)], 6.0, 60.0)
    np.testing.assert_array_equal(result.bmap.value, m.value)
    assert result.comparison is None
    assert result.summary["snr1_level_db"] == result.snr1_db
    assert result.accuracy_1db_db == pytest.approx(
        result.snr1_db + 10 * math.log10(ACCURACY_1DB_SNR)
    )
    paths = write_shape(result, tmp_path / "lib")
    assert [p.name for p in paths] == list(OUTPUT_NAMES)
    with fits.open(tmp_path / "lib" / "shape_map.fits") as hd:
        np.testing.assert_array_equal(hd["BEAM"].data, m.value)
    assert json.loads(paths[2].read_text()) == json.loads(json.dumps(result.summary))
    with pytest.raises(OutputExistsError):
        write_shape(result, tmp_path / "lib")
    again, paths2 = make_shape([clean_tod], tmp_path / "lib", force=True, pixel_arcmin=6.0)
    assert paths2 == paths and again.bmap.pixel_arcmin == 6.0


def test_noise_levels_match_the_paper(realistic):
    a = xr.open_dataset(realistic[("t1", "r1")], engine="h5netcdf").attrs
    one = [normalise_tod(realistic[("t1", "r1")])]
    two = one + [normalise_tod(realistic[("t1", "r2")])]
    six = [normalise_tod(p) for p in realistic.values()]
    m1, m2, m6 = (bin_map(s, 5.0) for s in (one, two, six))
    from beaminfer.products.shape import snr_level_db

    l1, l2, l6 = (snr_level_db(m) for m in (m1, m2, m6))
    # per-pixel noise ~ sigma / (r_k sqrt(n)): independent estimate from the sample density
    n_med = float(np.median(m1.hits[m1.hits > 0]))
    expect = 10 * math.log10(a["noise_sigma_mk"] / a["true_r_k_mk"] / math.sqrt(n_med))
    assert l1 == pytest.approx(expect, abs=1.0)
    assert -32.5 < l1 < -20.0
    # a second radiometer and more transits: noise down by sqrt(2), sqrt(6)
    assert l1 - l2 == pytest.approx(10 * math.log10(math.sqrt(2)), abs=0.05)
    assert l1 - l6 == pytest.approx(10 * math.log10(math.sqrt(6)), abs=0.05)
    # Fig. 4: one transit, two radiometers: shape recovered to ~1 dB down to about -20 dB
    acc2 = l2 + 10 * math.log10(ACCURACY_1DB_SNR)
    assert -23.0 < acc2 < -17.0
    # Fig. 5 (three transits, two radiometers) goes deeper, into the paper's -25..-32.5
    assert l6 < l2 - 2.0 and -32.5 < l6 < -25.0


def test_noisy_map_agrees_with_the_true_beam_within_its_noise(realistic):
    from beaminfer.config.scenario import load
    from beaminfer.instrument.realistic import load_grid_beam

    a = xr.open_dataset(realistic[("t1", "r1")], engine="h5netcdf").attrs
    beam = load_grid_beam(load(REALISTIC))
    s = [normalise_tod(realistic[("t1", k)]) for k in ("r1", "r2")]
    # the peak estimate is near the true peak (3' from x*, y* by coma; the lobe is skewed)
    for si in s:
        assert si.r_k_mk == pytest.approx(a["true_r_k_mk"], rel=0.01)
        assert math.hypot(si.x0 - a["grid_peak_x"], si.y0 - a["grid_peak_y"]) < 1.0 * RAD_PER_ARCMIN
    pix = 5.0
    m = bin_map(s, pix)
    # truth binned the same way, from the grid beam at the sample positions
    edges = pix * (np.arange(m.u_arcmin.size + 1) - m.u_arcmin.size / 2)
    sw = np.zeros(m.value.shape)
    swj = np.zeros(m.value.shape)
    for si in s:
        uu, vv = si.u_rad * ARCMIN_PER_RAD, si.v_rad * ARCMIN_PER_RAD
        w = si.sigma_b**-2.0
        j = beam.response(s[0].x0 + si.u_rad, s[0].y0 + si.v_rad)
        sw += np.histogram2d(vv, uu, bins=[edges, edges], weights=w)[0]
        swj += np.histogram2d(vv, uu, bins=[edges, edges], weights=w * j)[0]
    ok = (sw > 0) & (swj / np.where(sw > 0, sw, 1) < 0.1)  # below -10 dB: r_k error negligible
    pull = (m.value[ok] - swj[ok] / sw[ok]) / m.noise[ok]
    assert pull.size > 1000
    assert abs(np.mean(pull)) < 0.1
    assert 0.95 < np.std(pull) < 1.05


def test_same_optics_aligns_two_beams(realistic, tmp_path):
    from beaminfer.config.scenario import load, with_overrides

    sc = load(REALISTIC)
    sc2 = with_overrides(sc, beam={"y_star": sc.beam.y_star - 0.4 * math.pi / 180}, seed=7)
    from beaminfer.simulate.run import simulate

    (other,) = simulate(sc2, tmp_path / "beam2", progress=False)
    first = realistic[("t1", "r1")]
    with pytest.raises(BeamInferError, match="--same-optics"):
        run_shape([first, other, "--out", tmp_path / "no"])
    assert not (tmp_path / "no").exists()
    out = tmp_path / "yes"
    assert run_shape([first, other, "--same-optics", "--out", out, "--pixel-arcmin", 10]) == 0
    summ = json.loads((out / "shape_summary.json").read_text())
    c = [inp["centre"] for inp in summ["inputs"]]
    assert c[0][1] - c[1][1] == pytest.approx(0.4 * math.pi / 180, abs=0.3 * RAD_PER_ARCMIN)
    from astropy.io import fits

    with fits.open(out / "shape_map.fits") as hd:
        k = int(hd[0].header["CRPIX1"]) - 1
        # peaks aligned: the maximum is the centre pixel, which a 10' pixel averages to
        # 1 - <u^2 + v^2> / (2 sigma^2) ~ 0.96
        assert hd["BEAM"].data[k, k] == np.nanmax(hd["BEAM"].data)
        assert 0.93 < hd["BEAM"].data[k, k] < 1.0


def test_compare_fit_and_fit_normalisation(realistic, tmp_path):
    from astropy.io import fits

    from beaminfer.config.scenario import load
    from beaminfer.instrument.realistic import load_grid_beam

    tod = realistic[("t1", "r1")]
    a = xr.open_dataset(tod, engine="h5netcdf").attrs
    fit = {
        "model": "elliptical",
        "params": {
            "sigma_arcmin": {"value": a["grid_fit_sigma_arcmin"]},
            "r": {"value": a["grid_fit_r"]},
            "eps_deg": {"value": a["grid_fit_eps_deg"]},
            "x_star": {"value": a["grid_fit_x_star"]},
            "y_star": {"value": a["grid_fit_y_star"]},
            "r_k_mk": {"value": [a["true_r_k_mk"]]},
        },
        "files": [str(tod)],
        "inputs": [{"path": str(tod), "sha256": sha256_file(tod)}],
    }
    fit_path = tmp_path / "fit_elliptical.json"
    fit_path.write_text(json.dumps(fit))
    out = tmp_path / "cmp"
    argv = [tod, "--out", out, "--fit", fit_path, "--compare-fit", fit_path]
    assert run_shape(argv) == 0
    summ = json.loads((out / "shape_summary.json").read_text())
    assert summ["inputs"][0]["normalisation"].startswith("fit:")
    assert summ["inputs"][0]["r_k_mk"] == a["true_r_k_mk"]
    beam = load_grid_beam(load(REALISTIC))
    with fits.open(out / "shape_compare_fit.fits") as hd:
        h = hd["TRUE"].header
        n = hd["TRUE"].data.shape[0]
        ax = h["CDELT1"] * (np.arange(n) + 1 - h["CRPIX1"]) * RAD_PER_ARCMIN
        gu, gv = np.meshgrid(ax, ax, indexing="xy")
        truth = beam.response(h["X_CENTRE"] + gu, h["Y_CENTRE"] + gv)
        np.testing.assert_allclose(hd["TRUE"].data, truth, atol=1e-12)
        res = hd["TRUE_MINUS_FIT"].data
        # Figs. 6-7: the elliptical Gaussian follows the beam to a few % of the peak
        assert 0.01 < np.max(np.abs(res)) < 0.1
    assert (out / "shape_compare_fit.png").stat().st_size > 10_000


@pytest.mark.parametrize("case", ["none", "missing", "not_netcdf", "not_tod", "fit_mismatch"])
def test_bad_inputs_write_nothing(case, tmp_path, clean_tod):
    out = tmp_path / "out"
    if case == "none":
        argv, err = [], BeamInferError
    elif case == "missing":
        argv, err = [tmp_path / "nope.nc"], TODError
    elif case == "not_netcdf":
        (tmp_path / "x.nc").write_text("hello")
        argv, err = [tmp_path / "x.nc"], TODError
    elif case == "not_tod":
        xr.Dataset({"a": ("n", np.arange(3.0))}).to_netcdf(tmp_path / "y.nc", engine="h5netcdf")
        argv, err = [tmp_path / "y.nc"], TODError
    else:
        f = tmp_path / "fit.json"
        f.write_text(
            json.dumps(
                {
                    "params": {k: {"value": 1.0} for k in ("sigma_arcmin", "x_star", "y_star")}
                    | {"r_k_mk": {"value": [1.0]}},
                    "inputs": [{"sha256": "0" * 64}],
                }
            )
        )
        argv, err = [clean_tod, "--fit", f], BeamInferError
    with pytest.raises(err):
        run_shape([*argv, "--out", out])
    assert not out.exists()
