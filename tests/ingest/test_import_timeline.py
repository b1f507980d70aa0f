"""Issue 30: many-file timelines in ``beaminfer import`` (order, gaps, overlaps, the radius
cut, the files' checksums) and the spacecraft ephemeris given to ``import``.

The input is a raster over Jupiter written here in the generic format: its detector
frames are built (``frames_seeing``) from Jupiter's direction computed directly with
beaminfer's L2 model, and the radius cut is checked against the raster's own offsets.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import jupiter_seen_from_l2

from beaminfer.cli import main
from beaminfer.formats.files import sha256_file
from beaminfer.formats.tod import read_tod

EPOCH_UTC = "2026-03-01T00:00:00"
FWHM_ARCMIN = 12.0
N_FAR = 100
SIGMA_MK = 0.2


@pytest.fixture(scope="module")
def raster():
    """A 40 x 40 raster (1 s samples, UTC) over Jupiter and 100 samples far from it."""
    from astropy.time import Time, TimeDelta

    from beaminfer.ingest.synthetic import frames_seeing

    xs = np.linspace(-0.016, 0.016, 40)
    x = np.concatenate([np.repeat(xs, 40), np.full(N_FAR, 0.3)])
    y = np.concatenate([np.tile(xs, 40), np.zeros(N_FAR)])
    t = np.arange(x.size, dtype=float)
    jd = (Time(EPOCH_UTC, scale="utc") + TimeDelta(t, format="sec")).tdb.jd
    g, _ = jupiter_seen_from_l2(jd)
    sigma = math.radians(FWHM_ARCMIN / 60.0) / 2.3548
    rng = np.random.default_rng(3)
    signal = 50.0 * np.exp(-0.5 * (x**2 + y**2) / sigma**2) + rng.normal(0, SIGMA_MK, x.size)
    return {"t": t, "x": x, "y": y, "q": frames_seeing(g, x, y), "signal_mk": signal}


def _write(path, r, sl=slice(None), force=False, **attrs):
    from beaminfer.ingest.generic import write_generic

    data = {"time": r["t"][sl], "quaternion": r["q"][sl], "signal": r["signal_mk"][sl] * 1e-3}
    base = {
        "detector": "det_a",
        "time_scale": "UTC",
        "time_epoch": EPOCH_UTC,
        "pointing_frame": "ecliptic",
        "signal_unit": "K_RJ",
        "noise_sigma": SIGMA_MK * 1e-3,
        "sample_rate_hz": 1.0,
        "fwhm_arcmin": FWHM_ARCMIN,
    }
    return write_generic(path, data, {**base, **attrs}, force=force)


def _split(tmp_path, r, n=10, *, drop=None, overlap=0, name="day"):
    """The raster as ``n`` consecutive files (optionally one left out, or overlapping)."""
    edges = np.linspace(0, r["t"].size, n + 1).astype(int)
    folder = tmp_path / name
    folder.mkdir()
    paths = []
    for k in range(n):
        if k == drop:
            continue
        lo = max(0, edges[k] - (overlap if k else 0))
        paths.append(_write(folder / f"{name}_{k:02d}.nc", r, slice(lo, edges[k + 1])))
    return folder, paths


def _import(inputs, out, *extra):
    argv = ["import", "generic", *map(str, inputs), "--detector", "det_a", "--out", str(out)]
    return main([*argv, *extra])


def _same_tod(a, b):
    assert set(a.data_vars) == set(b.data_vars)
    for k in a.data_vars:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k].values, b[k].values), k
    skip = {"import_source", "import_source_sha256", "import_n_files"}
    assert {k: v for k, v in a.attrs.items() if k not in skip} == {
        k: v for k, v in b.attrs.items() if k not in skip
    }


@pytest.fixture(scope="module")
def whole(raster, tmp_path_factory):
    """The raster imported from one file."""
    tmp = tmp_path_factory.mktemp("whole")
    f = _write(tmp / "all.nc", raster)
    assert _import([f], tmp / "out") == 0
    return read_tod(tmp / "out" / "jupiter_1_det_a.nc"), f


def test_one_file_keeps_the_samples_within_five_fwhm(whole, raster):
    ds, f = whole
    r = raster
    z = np.sqrt(1 - r["x"] ** 2 - r["y"] ** 2)
    angle = 2 * np.arcsin(np.sqrt(r["x"] ** 2 + r["y"] ** 2 + (z - 1) ** 2) / 2)
    inside = angle <= math.radians(5 * FWHM_ARCMIN / 60)
    assert 0 < inside.sum() < 1600  # the cut bites: the raster's corners are outside
    np.testing.assert_array_equal(ds.time_s.values, r["t"][inside])
    assert np.max(np.abs(ds.x_t.values - r["x"][inside])) < 1e-9
    assert ds.attrs["import_cut_radius_deg"] == pytest.approx(1.0)
    assert ds.attrs["import_cut_radius_fwhm"] == 5.0
    assert ds.attrs["import_samples_read"] == r["t"].size
    assert ds.attrs["import_source_sha256"] == sha256_file(f)
    assert ds.attrs["import_spacecraft"] == "beaminfer L2 model"


def test_ten_files_by_glob_equal_one_file_bit_for_bit(whole, raster, tmp_path):
    folder, paths = _split(tmp_path, raster)
    out = tmp_path / "out"
    assert _import([folder / "day_*.nc"], out) == 0
    ds = read_tod(out / "jupiter_1_det_a.nc")
    _same_tod(ds, whole[0])
    assert ds.attrs["import_n_files"] == 10
    assert ds.attrs["import_source"].split("\n") == [p.name for p in paths]
    assert ds.attrs["import_source_sha256"].split("\n") == [sha256_file(p) for p in paths]


def test_files_in_any_order_are_put_in_time_order(whole, raster, tmp_path):
    _, paths = _split(tmp_path, raster)
    shuffled = [paths[i] for i in np.random.default_rng(0).permutation(len(paths))]
    assert _import(shuffled, tmp_path / "out") == 0
    _same_tod(read_tod(tmp_path / "out" / "jupiter_1_det_a.nc"), whole[0])


def test_repeated_boundary_samples_are_reconciled(whole, raster, tmp_path):
    _, paths = _split(tmp_path, raster, overlap=7)
    assert _import(paths, tmp_path / "out") == 0
    _same_tod(read_tod(tmp_path / "out" / "jupiter_1_det_a.nc"), whole[0])


def test_a_gap_is_refused_unless_accepted(raster, tmp_path, capsys):
    _, paths = _split(tmp_path, raster, drop=4)
    out = tmp_path / "out"
    assert _import(paths, out) == 2
    err = capsys.readouterr().err.strip()
    assert "a gap of 170 s after day_03.nc" in err and "\n" not in err, err
    assert not out.exists()
    assert _import(paths, out, "--max-gap-s", "200") == 0
    ds = read_tod(out / "jupiter_1_det_a.nc")
    assert float(ds.attrs["import_max_gap_s"]) == 200.0
    assert not np.any((ds.time_s.values >= 680) & (ds.time_s.values < 850))


def test_an_overlap_that_differs_is_refused(raster, tmp_path, capsys):
    _, paths = _split(tmp_path, raster, n=4)
    r = dict(raster)
    r["signal_mk"] = raster["signal_mk"] + 1.0  # other samples at the same times
    other = _write(tmp_path / "other.nc", r, slice(800, 900))
    out = tmp_path / "out"
    assert _import([*paths, other], out) == 2
    err = capsys.readouterr().err.strip()
    assert "differ" in err and "\n" not in err, err
    assert not out.exists()


def test_a_file_of_another_detector_is_refused(raster, tmp_path, capsys):
    _, paths = _split(tmp_path, raster, n=3)
    _write(paths[1], raster, slice(566, 1133), force=True, detector="det_b")
    assert _import(paths, tmp_path / "out") == 2
    assert "det_b" in capsys.readouterr().err


def test_spacecraft_ephemeris_given_to_import(whole, raster, tmp_path):
    """A Horizons VECTORS table of the L2 orbit gives the L2 model's geometry; recorded."""
    from astropy.time import Time
    from horizons_tables import to_icrs as _to_icrs
    from horizons_tables import write_horizons

    from beaminfer.geometry.ephemeris import L2_ORIGIN_BODY, Orbit, tabulate_body

    jd0 = Time(EPOCH_UTC, scale="utc").tdb.jd
    jd = jd0 - 0.5 + np.arange(0, 2.0, 1.0 / 24.0)
    orbit = Orbit(tabulate_body("sun", jd[0], jd[-1]), tabulate_body(L2_ORIGIN_BODY, jd[0], jd[-1]))
    pos, vel = _to_icrs(orbit.position_km(jd)), _to_icrs(orbit.velocity_km_s(jd))
    f = write_horizons(tmp_path / "sc.csv", jd, pos, vel)
    out = tmp_path / "out"
    assert _import([whole[1]], out, "--spacecraft-ephemeris", str(f)) == 0
    ds = read_tod(out / "jupiter_1_det_a.nc")
    ref = whole[0]
    assert ds.attrs["import_spacecraft"] == "spacecraft ephemeris"
    assert ds.attrs["import_spacecraft_ephemeris_sha256"] == sha256_file(f)
    np.testing.assert_array_equal(ds.time_s.values, ref.time_s.values)
    assert np.max(np.abs(ds.x_t.values - ref.x_t.values)) < 1e-9
    assert np.max(np.abs(ds.distance_km.values / ref.distance_km.values - 1)) < 1e-9
    # a table that misses the TOD: one line, nothing written
    short = write_horizons(tmp_path / "short.csv", jd[:10], pos[:10], vel[:10])
    out2 = tmp_path / "out2"
    assert _import([whole[1]], out2, "--spacecraft-ephemeris", str(short)) == 2
    assert not out2.exists()


def test_blocks_of_a_file_do_not_change_the_import(whole, monkeypatch, tmp_path):
    """A file cut in blocks (bounded memory) keeps the same samples, bit for bit."""
    import beaminfer.ingest.timeline as timeline

    monkeypatch.setattr(timeline, "CUT_BLOCK", 97)
    assert _import([whole[1]], tmp_path / "out") == 0
    _same_tod(read_tod(tmp_path / "out" / "jupiter_1_det_a.nc"), whole[0])


def test_the_files_are_collected_every_million_samples_not_every_file(
    whole, raster, monkeypatch, tmp_path
):
    """The import frees the readers' buffers by samples read, not per file: ten small
    files (1700 samples) run no full collection (each costs ~0.2 s with JAX loaded); with
    a threshold of 400 samples, one collection each time 400 were read, and the same TOD."""
    import beaminfer.ingest.timeline as timeline

    calls = []
    monkeypatch.setattr(timeline.gc, "collect", lambda *a: calls.append(a) or 0)
    _, paths = _split(tmp_path, raster)
    assert _import(paths, tmp_path / "out") == 0
    assert calls == []
    monkeypatch.setattr(timeline, "COLLECT_EVERY_SAMPLES", 400)
    assert _import(paths, tmp_path / "out2") == 0
    # files of 170 samples: the running count passes 400 after files 3, 6 and 9
    assert len(calls) == raster["t"].size // 170 // 3
    _same_tod(read_tod(tmp_path / "out2" / "jupiter_1_det_a.nc"), whole[0])


@pytest.mark.parametrize("case", ["frame", "time scale", "order", "span"])
def test_bad_horizons_files_given_to_import(case, whole, tmp_path, capsys):
    """Wrong frame, wrong time scale, times out of order, a span that misses the transit:
    one line, exit 2, nothing written."""
    from astropy.time import Time
    from horizons_tables import to_icrs as _to_icrs
    from horizons_tables import write_horizons

    from beaminfer.geometry.ephemeris import L2_ORIGIN_BODY, Orbit, tabulate_body

    jd0 = Time(EPOCH_UTC, scale="utc").tdb.jd
    jd = jd0 - 0.5 + np.arange(0, 2.0, 1.0 / 24.0)
    orbit = Orbit(tabulate_body("sun", jd[0], jd[-1]), tabulate_body(L2_ORIGIN_BODY, jd[0], jd[-1]))
    pos, vel = _to_icrs(orbit.position_km(jd)), _to_icrs(orbit.velocity_km_s(jd))
    opts, needle = {
        "frame": ({"frame": "FK4/B1950.0"}, "reference frame"),
        "time scale": ({"time_col": "JDUT"}, "time scale"),
        "order": ({}, "not increasing"),
        "span": ({}, "covers"),
    }[case]
    if case == "order":
        jd = jd.copy()
        jd[[5, 6]] = jd[[6, 5]]
    if case == "span":
        jd, pos, vel = jd[-10:], pos[-10:], vel[-10:]  # starts after the transit's samples
    f = write_horizons(tmp_path / "sc.csv", jd, pos, vel, **opts)
    out = tmp_path / "out"
    assert _import([whole[1]], out, "--spacecraft-ephemeris", str(f)) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err, err
    assert not out.exists()


def test_the_files_own_positions_are_used_and_recorded(whole, raster, tmp_path):
    """A file with spacecraft_position_km uses them (even with --spacecraft-ephemeris)."""
    from astropy.time import Time, TimeDelta
    from horizons_tables import write_horizons

    from beaminfer.geometry.ephemeris import L2_ORIGIN_BODY, Orbit, tabulate_body

    jd = (Time(EPOCH_UTC, scale="utc") + TimeDelta(raster["t"], format="sec")).tdb.jd
    orbit = Orbit(tabulate_body("sun", jd[0], jd[-1]), tabulate_body(L2_ORIGIN_BODY, jd[0], jd[-1]))
    from beaminfer.ingest.generic import write_generic

    data = {
        "time": raster["t"],
        "quaternion": raster["q"],
        "signal": raster["signal_mk"] * 1e-3,
        "spacecraft_position_km": orbit.position_km(jd),
    }
    attrs = {
        "detector": "det_a",
        "time_scale": "UTC",
        "time_epoch": EPOCH_UTC,
        "pointing_frame": "ecliptic",
        "signal_unit": "K_RJ",
        "noise_sigma": SIGMA_MK * 1e-3,
        "sample_rate_hz": 1.0,
        "fwhm_arcmin": FWHM_ARCMIN,
    }
    f = write_generic(tmp_path / "with_pos.nc", data, attrs)
    far = write_horizons(  # a table far from the truth: must not be used
        tmp_path / "sc.csv", jd[0] - 1 + np.arange(6.0), np.full((6, 3), 1e9), np.zeros((6, 3))
    )
    out = tmp_path / "out"
    assert _import([f], out, "--spacecraft-ephemeris", str(far)) == 0
    ds = read_tod(out / "jupiter_1_det_a.nc")
    assert ds.attrs["import_spacecraft"] == "file"
    ref = whole[0]
    np.testing.assert_array_equal(ds.time_s.values, ref.time_s.values)
    assert np.max(np.abs(ds.x_t.values - ref.x_t.values)) < 1e-9
    assert np.max(np.abs(ds.distance_km.values / ref.distance_km.values - 1)) < 1e-9


def test_litebird_observations_in_several_files(raster, tmp_path):
    """litebird_sim writes one file per observation: three files, each with its own
    start time, import as the one file does (times to the MJD epochs' microsecond)."""
    from astropy.time import Time, TimeDelta
    from litebird_files import litebird_file as _litebird_file

    det = "000_000_003_QA_040_T"
    whole = _litebird_file(tmp_path / "all.h5", raster, with_pointings=False)
    edges = [0, 566, 1133, raster["t"].size]
    parts = []
    for k in range(3):
        sl = slice(edges[k], edges[k + 1])
        piece = {key: raster[key][sl] for key in ("t", "q", "signal_mk")}
        start = (Time(EPOCH_UTC, scale="utc") + TimeDelta(edges[k], format="sec")).isot
        parts.append(
            _litebird_file(
                tmp_path / f"obs_{k:04d}.h5", piece, with_pointings=False, epoch_utc=start
            )
        )
    argv = ["import", "litebird", "--detector", det, "--radius-deg", "1.0"]
    assert main([*argv[:2], str(whole), *argv[2:], "--out", str(tmp_path / "one")]) == 0
    assert (
        main([*argv[:2], *map(str, parts[::-1]), *argv[2:], "--out", str(tmp_path / "many")]) == 0
    )
    a = read_tod(next((tmp_path / "one").glob("*.nc")))
    b = read_tod(next((tmp_path / "many").glob("*.nc")))
    assert a.sizes["sample"] == b.sizes["sample"] > 0
    assert np.max(np.abs(a.time_s.values - b.time_s.values)) < 1e-5
    assert np.max(np.abs(a.x_t.values - b.x_t.values)) < 1e-9
    np.testing.assert_array_equal(a.total_mk.values, b.total_mk.values)
    assert b.attrs["import_n_files"] == 3
    assert b.attrs["import_source"].split("\n") == [p.name for p in parts]
