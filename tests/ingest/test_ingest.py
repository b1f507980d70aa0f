"""Issue 19: importing external TOD (generic netCDF, litebird_sim HDF5) as transit TODs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import MODELS, jupiter_seen_from_l2
from litebird_files import EPOCH_UTC, FREQ_GHZ, SIGMA_MK
from litebird_files import litebird_angles as _litebird_angles
from litebird_files import litebird_file as _litebird_file

from beaminfer.errors import BeamInferError

# ---------------------------------------------------------------- round trip


@pytest.fixture(scope="module")
def roundtrip(tmp_path_factory):
    """Jupiter I simulated by the library, exported to the generic format, imported."""
    from beaminfer.config.scenario import load
    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.export import export_simulation
    from beaminfer.ingest.generic import read_generic
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import simulate_transit
    from beaminfer.simulate.transits import find_transits

    sc = load(MODELS / "paper_jupiter1_elliptical.toml")
    geom = build_geometry(sc)
    rings = find_transits(geom, "jupiter", sc.beam.x_star, math.radians(4.15))[0]
    sim = simulate_transit(sc, geom, "jupiter", 1, rings, sc.seed)
    path = tmp_path_factory.mktemp("rt") / "jupiter_generic.nc"
    export_simulation(sim, sc, path, geom=geom)
    imported = transit_datasets(read_generic(path), "jupiter")
    return sim, imported, path


def test_roundtrip_same_samples_and_geometry(roundtrip):
    sim, imported, _ = roundtrip
    assert len(imported) == 1
    imp = imported[0]
    assert imp.sizes["sample"] == sim.sizes["sample"]
    np.testing.assert_array_equal(imp.ring.values, sim.ring.values)
    assert np.max(np.abs(imp.x_t.values - sim.x_t.values)) < 1e-9
    assert np.max(np.abs(imp.y_t.values - sim.y_t.values)) < 1e-9
    for k in ("jac_x_d1", "jac_x_d2", "jac_y_d1", "jac_y_d2"):
        assert np.max(np.abs(imp[k].values - sim[k].values)) < 1e-9, k
    for k in ("smear_x", "smear_y"):  # neighbour differences (with the planet's own motion,
        # 3e-10 per sample) vs the simulator's frame change over one phase step
        scale = np.max(np.abs(sim[k].values))
        assert np.max(np.abs(imp[k].values - sim[k].values)) < 1e-2 * scale + 1e-9, k
    rel = np.abs(imp.distance_km.values / sim.distance_km.values - 1.0)
    assert rel.max() < 1e-8
    assert imp.attrs["import_pointing_model"] == "rings"


def test_roundtrip_same_map_fit(roundtrip):
    from beaminfer.api import fit

    sim, imported, _ = roundtrip
    a, b = fit(sim), fit(imported[0])
    for name, p in a["params"].items():
        value, error = np.ravel(p["value"])[0], np.ravel(p["error"])[0]
        assert abs(value - np.ravel(b["params"][name]["value"])[0]) < 0.1 * error, name
    assert abs(a["chi2_dof"] - b["chi2_dof"]) < 1e-3


def test_cli_import_writes_a_tod_that_fits(roundtrip, tmp_path, capsys):
    from beaminfer.cli import main
    from beaminfer.formats.files import sha256_file
    from beaminfer.formats.tod import read_tod

    _, _, path = roundtrip
    out = tmp_path / "imp"
    code = main(["import", "generic", str(path), "--detector", "paper_jupiter1_elliptical",
                 "--planet", "jupiter", "--out", str(out)])  # fmt: skip
    assert code == 0
    files = sorted(out.glob("*.nc"))
    assert [f.name for f in files] == ["jupiter_1_paper_jupiter1_elliptical.nc"]
    ds = read_tod(files[0])
    assert ds.attrs["import_source_sha256"] == sha256_file(path)
    assert ds.attrs["import_pointing_frame"] == "ecliptic"
    assert ds.attrs["import_detector"] == "paper_jupiter1_elliptical"
    assert main(["fit", str(files[0])]) == 0


# ---------------------------------------------------------------- conventions


def test_angles_follow_litebird_convention():
    from beaminfer.ingest.quaternions import axes, from_angles, normalise

    q = normalise(np.random.default_rng(3).normal(size=(50, 4)))
    back = from_angles(*_litebird_angles(q))
    for a, b in zip(axes(q), axes(back), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_cmb_to_rj_is_the_planck_derivative():
    from beaminfer.ingest.units import H_OVER_K_K_S, T_CMB_K, cmb_to_rj, to_mk_rj_factor

    x0 = H_OVER_K_K_S * 100e9

    def t_ant(t):  # antenna temperature of a blackbody at t (K)
        return x0 / math.expm1(x0 / t)

    h = 1e-4
    numeric = (t_ant(T_CMB_K + h) - t_ant(T_CMB_K - h)) / (2 * h)
    assert cmb_to_rj(100.0) == pytest.approx(numeric, rel=1e-7)
    assert to_mk_rj_factor("K_CMB", 100.0, "x") == pytest.approx(1e3 * numeric, rel=1e-7)
    assert to_mk_rj_factor("K_RJ", None, "x") == 1e3


# ---------------------------------------------------------------- continuous scanning

BEAM = {"sigma": 14.0 * math.pi / 10800, "r": 1.25, "eps_deg": 20.0, "x": 1.0e-3, "y": -5.0e-4}
R_K_MK = 40.0


def _beam(x, y):
    sp = BEAM["sigma"] * math.sqrt(BEAM["r"])
    sm = BEAM["sigma"] / math.sqrt(BEAM["r"])
    e = math.radians(BEAM["eps_deg"])
    u, v = x - BEAM["x"], y - BEAM["y"]
    a, b = math.cos(e) * u + math.sin(e) * v, -math.sin(e) * u + math.cos(e) * v
    return np.exp(-0.5 * (a**2 / sp**2 + b**2 / sm**2))


@pytest.fixture(scope="module")
def raster():
    """A raster scan over Jupiter (1 s samples, UTC times), the truth and its quaternions."""
    from astropy.time import Time, TimeDelta

    from beaminfer.ingest.synthetic import frames_seeing

    n_row, n_col = 70, 70
    xs = np.linspace(-0.018, 0.018, n_row)
    ys = np.linspace(-0.018, 0.018, n_col)
    x = np.repeat(xs, n_col)
    y = np.tile(ys, n_row)
    x = np.concatenate([x, np.full(200, 0.2)])  # outside the patch: left out
    y = np.concatenate([y, np.zeros(200)])
    t = np.arange(x.size, dtype=float)
    jd = (Time(EPOCH_UTC, scale="utc") + TimeDelta(t, format="sec")).tdb.jd  # independent
    g, d = jupiter_seen_from_l2(jd)
    q = frames_seeing(g, x, y)
    corr = (np.mean(d[:-200]) / d) ** 2
    rng = np.random.default_rng(7)
    signal_mk = R_K_MK * corr * _beam(x, y) + rng.normal(0.0, SIGMA_MK, x.size)
    return {"t": t, "x": x, "y": y, "q": q, "signal_mk": signal_mk}


def _generic(path, r, **changes):
    from beaminfer.ingest.generic import write_generic
    from beaminfer.ingest.units import cmb_to_rj

    to_k_cmb = 1e-3 / cmb_to_rj(FREQ_GHZ)
    data = {"time": r["t"], "quaternion": r["q"], "signal": r["signal_mk"] * to_k_cmb}
    attrs = {
        "detector": "det_a",
        "time_scale": "UTC",
        "time_epoch": EPOCH_UTC,
        "pointing_frame": "ecliptic",
        "signal_unit": "K_CMB",
        "frequency_ghz": FREQ_GHZ,
        "noise_sigma": SIGMA_MK * to_k_cmb,
    }
    for k, v in changes.items():
        if v is None:
            data.pop(k, None)
            attrs.pop(k, None)
        elif k in data:
            data[k] = v
        else:
            attrs[k] = v
    return write_generic(path, data, attrs)


def test_continuous_import_geometry_chunks_and_units(raster, tmp_path):
    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.generic import read_generic

    path = _generic(tmp_path / "raster.nc", raster)
    (ds,) = transit_datasets(read_generic(path, "det_a"), "jupiter", chunk_s=600.0)
    n = ds.sizes["sample"]
    assert n == 70 * 70  # the 200 far samples are outside the patch
    assert np.max(np.abs(ds.x_t.values - raster["x"][:n])) < 1e-9  # UTC -> TDB right
    assert np.max(np.abs(ds.y_t.values - raster["y"][:n])) < 1e-9
    np.testing.assert_array_equal(ds.ring.values, np.floor(raster["t"][:n] / 600.0))
    z = np.sqrt(1 - ds.x_t.values**2 - ds.y_t.values**2)
    np.testing.assert_allclose(ds.jac_x_d1.values, -z, atol=1e-12)
    np.testing.assert_allclose(ds.jac_y_d2.values, -z, atol=1e-12)
    assert np.max(np.abs(ds.jac_x_d2.values)) < 1e-12
    np.testing.assert_allclose(ds.total_mk.values, raster["signal_mk"][:n], rtol=1e-12)
    assert ds.attrs["noise_sigma_mk"] == pytest.approx(SIGMA_MK, rel=1e-12)
    assert ds.attrs["import_pointing_model"] == "chunks"
    assert ds.attrs["import_time_scale"] == "UTC"


def test_continuous_import_fit_recovers_the_beam(raster, tmp_path):
    from beaminfer.api import fit
    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.generic import read_generic

    (ds,) = transit_datasets(read_generic(_generic(tmp_path / "r.nc", raster)), "jupiter")
    res = fit(ds)
    p = res["params"]
    truth = {
        "sigma_arcmin": BEAM["sigma"] * 10800 / math.pi,
        "r": BEAM["r"],
        "eps_deg": BEAM["eps_deg"],
        "r_k_mk": R_K_MK,
    }
    for name, value in truth.items():
        got, error = np.ravel(p[name]["value"])[0], np.ravel(p[name]["error"])[0]
        assert abs(got - value) < 3 * error, name
    assert abs(p["x_star"]["value"] - BEAM["x"]) < 3 * p["x_star"]["error"]
    assert abs(p["y_star"]["value"] - BEAM["y"]) < 3 * p["y_star"]["error"]
    assert abs(res["chi2_dof"] - 1.0) < 0.05


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"quaternion": None}, "no pointing"),
        ({"signal_unit": "Jy"}, "signal unit 'Jy'"),
        ({"pointing_frame": None}, "pointing frame is not stated"),
        ({"time_scale": "GPS"}, "time scale"),
        ({"signal_unit": "K_CMB", "frequency_ghz": None}, "needs the detector frequency"),
    ],
)
def test_bad_input_one_line_nothing_written(raster, tmp_path, capsys, change, words):
    from beaminfer.cli import main

    path = _generic(tmp_path / "bad.nc", raster, **change)
    out = tmp_path / "out"
    assert main(["import", "generic", str(path), "--detector", "det_a", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err
    assert not out.exists()


def test_no_transit_one_line_nothing_written(raster, tmp_path, capsys):
    from beaminfer.cli import main
    from beaminfer.ingest.quaternions import multiply

    away = multiply(raster["q"], [1.0, 0.0, 0.0, 0.0])  # turned by 180 deg: facing away
    path = _generic(tmp_path / "away.nc", raster, quaternion=away)
    out = tmp_path / "out"
    assert main(["import", "generic", str(path), "--detector", "det_a", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no transit of jupiter" in err and "\n" not in err
    assert not out.exists()


def test_wrong_detector_is_refused(raster, tmp_path):
    from beaminfer.ingest.generic import read_generic

    with pytest.raises(BeamInferError, match="detector 'det_b' not in the file"):
        read_generic(_generic(tmp_path / "r.nc", raster), "det_b")


def test_icrs_frame_is_rotated_to_the_ecliptic(raster, tmp_path):
    from beaminfer.geometry.ephemeris import icrs_to_ecliptic_matrix
    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.generic import read_generic
    from beaminfer.ingest.quaternions import from_matrix, multiply

    to_icrs = from_matrix(icrs_to_ecliptic_matrix().T)
    q_icrs = multiply(to_icrs, raster["q"])
    path = _generic(tmp_path / "icrs.nc", raster, quaternion=q_icrs, pointing_frame="icrs")
    (ds,) = transit_datasets(read_generic(path), "jupiter")
    assert np.max(np.abs(ds.x_t.values - raster["x"][: ds.sizes["sample"]])) < 1e-9


# ---------------------------------------------------------------- litebird_sim layout


@pytest.mark.parametrize("with_pointings", [False, True])
def test_litebird_layout(raster, tmp_path, with_pointings):
    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.litebird import read_litebird

    path = _litebird_file(tmp_path / "obs_0000.h5", raster, with_pointings=with_pointings)
    ext = read_litebird(path, "000_000_003_QA_040_T")
    assert ext.noise_sigma_mk == pytest.approx(SIGMA_MK, rel=1e-9)
    np.testing.assert_array_equal(np.flatnonzero(ext.flags), np.arange(10, 20))
    (ds,) = transit_datasets(ext, "jupiter")
    n = ds.sizes["sample"]
    assert np.max(np.abs(ds.x_t.values - raster["x"][:n])) < 1e-9
    assert np.max(np.abs(ds.y_t.values - raster["y"][:n])) < 1e-9
    np.testing.assert_allclose(ds.total_mk.values, raster["signal_mk"][:n], rtol=1e-9)
    assert ds.attrs["import_format"] == "litebird_sim"


def test_litebird_missing_pointing_is_refused(raster, tmp_path):
    import h5py

    from beaminfer.ingest.litebird import read_litebird

    path = _litebird_file(tmp_path / "obs.h5", raster, with_pointings=False)
    with h5py.File(path, "a") as f:
        del f["pointing_provider_rot_quaternion"]
    with pytest.raises(BeamInferError, match="no pointing"):
        read_litebird(path, "other")


# ---------------------------------------------------------------- a file made by litebird_sim

LBS_FILE = MODELS.parent / "tests" / "data" / "litebird_jupiter.h5"
LBS_DETECTOR = "L1-040_demo"


@pytest.fixture(scope="module")
def litebird_transit():
    """The transit of the litebird_sim-made sample (scripts/make_litebird_sample.py)."""
    import h5py

    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.litebird import read_litebird

    (ds,) = transit_datasets(read_litebird(LBS_FILE, LBS_DETECTOR), "jupiter")
    with h5py.File(LBS_FILE) as f:
        ref = (f["reference_index"][()], f["reference_angle_rad"][()])
        truth = json.loads(f.attrs["beaminfer_truth"])
    return ds, ref, truth


def test_litebird_sim_angles_agree_with_litebird_sim(litebird_transit):
    ds, (ref_index, ref_angle), _ = litebird_transit
    rate = float(ds.attrs["sample_rate_hz"])
    index = np.rint(ds.time_s.values * rate).astype(np.int64)
    np.testing.assert_array_equal(index, ref_index)  # the same samples in the patch
    angle = np.arccos(np.sqrt(1.0 - ds.x_t.values**2 - ds.y_t.values**2))
    assert np.max(np.abs(angle - ref_angle)) * 10800 / math.pi < 0.1  # arcmin


def test_litebird_sim_fit_recovers_the_beam(litebird_transit):
    from beaminfer.api import fit

    ds, _, truth = litebird_transit
    res = fit(ds)
    p = res["params"]
    mean_d = float(ds.attrs["mean_distance_km"])
    want = {
        "sigma_arcmin": truth["sigma_arcmin"],
        "r": truth["r"],
        "eps_deg": truth["eps_deg"],
        "x_star": truth["x_star"],
        "y_star": truth["y_star"],
        "r_k_mk": 1e3 * truth["t_b_k"] * truth["area_km2"] / mean_d**2 / truth["omega_sr"],
    }
    for name, value in want.items():
        got, error = np.ravel(p[name]["value"])[0], np.ravel(p[name]["error"])[0]
        assert abs(got - value) < 3 * error, name
    assert abs(res["chi2_dof"] - 1.0) < 0.03


def test_cli_import_litebird(tmp_path):
    from beaminfer.cli import main

    out = tmp_path / "lbs"
    argv = ["import", "litebird", str(LBS_FILE), "--detector", LBS_DETECTOR, "--out", str(out)]
    assert main(argv) == 0
    assert [f.name for f in out.glob("*.nc")] == [f"jupiter_1_{LBS_DETECTOR}.nc"]
    assert main(argv) == 2  # exists: refused without --force


@pytest.mark.slow
def test_litebird_sim_sample_and_pointing_fit_run_unchanged(litebird_transit):
    from beaminfer.api import fit, sample

    ds, _, truth = litebird_transit
    post = sample(ds, chains=2, draws=200, warmup=200, seed=1, cache=False).posterior
    sigma = post["sigma_arcmin"].values.ravel()
    assert abs(sigma.mean() - truth["sigma_arcmin"]) < 3 * sigma.std()
    from beaminfer.ingest.convert import transit_datasets
    from beaminfer.ingest.litebird import read_litebird

    ext = read_litebird(LBS_FILE, LBS_DETECTOR)
    (daily,) = transit_datasets(ext, "jupiter", chunk_s=86400.0)  # one (d1, d2) a day
    assert daily.attrs["n_rings"] > 1
    res = fit(daily, pointing=True)
    p = res["params"]["sigma_arcmin"]
    assert abs(p["value"] - truth["sigma_arcmin"]) < 3 * p["error"]
