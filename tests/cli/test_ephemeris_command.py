"""``beaminfer ephemeris`` (issue 30): the planet track and the predicted transit times.

The track's RA/Dec and ecliptic coordinates are checked against astropy's own frame
transformation of the geometry's direction; the predicted transit time against the
simulated TOD of the same scenario (the sample that passes closest to the beam centre).
"""

from __future__ import annotations

import csv
import math

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import ICRS, BarycentricMeanEcliptic, CartesianRepresentation
from helpers import MODELS

from beaminfer.cli import main
from beaminfer.config.scenario import loads
from beaminfer.formats.tod import read_tod
from beaminfer.simulate.mission import build_geometry

DAYS = 40.0  # the paper scenario's first Jupiter transit is on day 33


def _scenario_text():
    text = (MODELS / "paper_jupiter1_elliptical.toml").read_text()
    return text.replace("duration_days = 365.25", f"duration_days = {DAYS}")


def _read(path):
    with open(path) as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    return list(csv.DictReader(lines))


def _header(path):
    with open(path) as f:
        return dict(ln[2:].strip().split(": ", 1) for ln in f if ln.startswith("# "))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("eph")
    sc = tmp / "s.toml"
    sc.write_text(_scenario_text())
    out = tmp / "track.csv"
    assert main(["ephemeris", str(sc), "--out", str(out), "--step-h", "6"]) == 0
    return tmp, sc, out


def test_track_columns_against_astropy(written):
    tmp, sc_path, out = written
    rows = _read(out)
    assert len(rows) == int(DAYS * 4) + 1
    geom = build_geometry(loads(sc_path.read_text(), str(sc_path)))
    jd = np.array([float(r["jd_tdb"]) for r in rows])
    assert abs(jd[0] - geom.jd_start) < 1e-8 and abs(jd[1] - jd[0] - 0.25) < 1e-8
    g, dist = geom.planet_direction("jupiter", jd)
    c = BarycentricMeanEcliptic(CartesianRepresentation(g.T), equinox="J2000").transform_to(ICRS())
    ra = np.array([float(r["ra_deg"]) for r in rows])
    dec = np.array([float(r["dec_deg"]) for r in rows])
    assert np.abs(ra - c.spherical.lon.to_value(u.deg)).max() < 1e-7
    assert np.abs(dec - c.spherical.lat.to_value(u.deg)).max() < 1e-7
    lon = np.array([float(r["ecl_lon_deg"]) for r in rows])
    lat = np.array([float(r["ecl_lat_deg"]) for r in rows])
    assert np.abs(lon - np.degrees(np.arctan2(g[:, 1], g[:, 0])) % 360).max() < 1e-7
    assert np.abs(lat - np.degrees(np.arcsin(g[:, 2]))).max() < 1e-7
    d = np.array([float(r["distance_km"]) for r in rows])
    assert np.abs(d / dist - 1).max() < 1e-10
    # the spin-axis angle of the ring in progress
    ring = np.array([int(r["ring"]) for r in rows])
    step_d = geom.law.pointing_period_h / 24.0
    expect = np.floor((jd - geom.jd_start) / step_d + 1e-9)  # the end: in the last ring
    np.testing.assert_array_equal(ring, np.minimum(expect, len(geom.rings) - 1))
    theta = np.degrees(np.arccos(np.sum(g * geom.rings.s[ring], axis=-1)))
    assert np.abs(np.array([float(r["spin_axis_angle_deg"]) for r in rows]) - theta).max() < 1e-7
    head = _header(out)
    assert head["scenario"] == str(sc_path) and len(head["scenario_sha256"]) == 64
    assert "beaminfer_version" in head and head["spacecraft_orbit"] == "l2 model"


def test_predicted_transit_matches_the_simulated_tod(written):
    """The predicted time falls where the simulated samples pass closest to the beam centre."""
    tmp, sc_path, out = written
    rows = _read(tmp / "track_transits.csv")
    assert [(r["detector"], r["planet"], r["transit"]) for r in rows] == [("beam", "jupiter", "1")]
    assert rows[0]["crosses"] == "true"
    assert main(["simulate", str(sc_path), "--out", str(tmp / "sim"), "--quiet"]) == 0
    ds = read_tod(tmp / "sim" / "jupiter_1.nc")
    sc = loads(sc_path.read_text(), str(sc_path))
    x, y = ds.x_t.values, ds.y_t.values
    near = np.argmin(np.hypot(x - sc.beam.x_star, y - sc.beam.y_star))
    jd_near = float(ds.attrs["jd_start_tdb"]) + float(ds.time_s.values[near]) / 86400.0
    period_d = sc.scanning.pointing_period_h / 24.0
    assert abs(float(rows[0]["jd_tdb"]) - jd_near) < 0.25 * period_d  # measured: 3 min
    assert int(rows[0]["first_ring"]) <= int(rows[0]["ring"]) <= int(rows[0]["last_ring"])


def test_focalplane_detectors_and_a_refused_overwrite(written, tmp_path, capsys):
    _, sc_path, out = written
    fp = MODELS / "focalplanes" / "lfi.toml"
    target = tmp_path / "t.csv"
    assert main(["ephemeris", str(sc_path), "--out", str(target), "--focalplane", str(fp)]) == 0
    from beaminfer.config import focalplane

    names = {d.name for d in focalplane.load(fp).detectors}
    seen = {r["detector"] for r in _read(tmp_path / "t_transits.csv")}
    assert seen and seen <= names
    before = target.read_bytes()
    assert main(["ephemeris", str(sc_path), "--out", str(target)]) == 2
    assert "exists" in capsys.readouterr().err
    assert target.read_bytes() == before
    assert main(["ephemeris", str(sc_path), "--out", str(tmp_path / "x.csv"), "--step-h", "0"]) == 2
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x_transits.csv").exists()
    assert math.isfinite(float(_read(target)[0]["ra_deg"]))


def test_a_spacecraft_table_that_misses_the_mission(tmp_path, capsys):
    """mission.spacecraft_ephemeris covering 5 of the 40 days: one line, exit 2, no file."""
    from horizons_tables import to_icrs as _to_icrs
    from horizons_tables import write_horizons

    sc0 = loads(_scenario_text())
    geom = build_geometry(sc0)
    jd = geom.jd_start + np.arange(0.0, 5.0, 1.0 / 24.0)
    pos, vel = geom.orbit.position_km(jd), geom.orbit.velocity_km_s(jd)
    write_horizons(tmp_path / "sc.csv", jd, _to_icrs(pos), _to_icrs(vel))
    text = _scenario_text().replace("[scanning]", 'spacecraft_ephemeris = "sc.csv"\n\n[scanning]')
    (tmp_path / "s.toml").write_text(text)
    out = tmp_path / "t.csv"
    assert main(["ephemeris", str(tmp_path / "s.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "covers" in err and "\n" not in err, err
    assert not out.exists() and not (tmp_path / "t_transits.csv").exists()
