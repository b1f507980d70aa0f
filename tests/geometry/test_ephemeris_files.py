"""Spacecraft and planet ephemerides from files (issue 30): Horizons VECTORS and OBSERVER
tables, plain CSV and netCDF tables, and their errors.

The tables are written here, in the layout JPL Horizons uses, from beaminfer's own
Lissajous orbit; the frames are converted with astropy's coordinate transformations (and,
for Horizons's "Ecliptic of J2000.0", the explicit IAU 1976 obliquity rotation), not with
the matrices the reader uses.
"""

from __future__ import annotations

import contextlib
import io

import astropy.units as u
import numpy as np
import pytest
from astropy.time import Time
from helpers import MODELS
from horizons_tables import to_icrs as _to_icrs
from horizons_tables import write_horizons

from beaminfer.cli import main
from beaminfer.config.scenario import loads
from beaminfer.errors import EphemerisError
from beaminfer.formats.ephemeris_tables import (
    AU_KM,
    read_observer_table,
    read_state_table,
    write_state_csv,
)
from beaminfer.geometry.ephemeris import apparent_direction, tabulate_body
from beaminfer.geometry.spacecraft import observed_planet, tabulated_orbit
from beaminfer.simulate.mission import build_geometry

ARCMIN = np.radians(1.0 / 60.0)
START = "2004-05-01T00:00:00"
DAYS = 20.0


def _scenario(extra: str = "", days: float = DAYS):
    text = (MODELS / "paper_jupiter1_elliptical.toml").read_text()
    text = text.replace(
        "duration_days = 365.25",
        f"duration_days = {days}\nlissajous_amplitude_y_km = 3.0e5\n"
        f"lissajous_amplitude_z_km = 2.5e5\nlissajous_period_days = 180.0\n{extra}",
    )
    return text


def _angle(a, b):
    """Angle between unit vectors (rad), from the chord: exact near 0, unlike arccos."""
    return 2.0 * np.arcsin(np.linalg.norm(a - b, axis=-1) / 2.0)


@pytest.fixture(scope="module")
def lissajous():
    """beaminfer's Lissajous orbit over 20 days and its geometry."""
    return build_geometry(loads(_scenario()))


def _horizons_ecliptic(icrs):
    e = np.radians(84381.448 / 3600.0)
    x, y, z = icrs.T
    return np.stack([x, np.cos(e) * y + np.sin(e) * z, -np.sin(e) * y + np.cos(e) * z], -1)


def _hourly(geom, days=DAYS):
    jd = geom.jd_start + np.arange(0.0, days + 1.0 / 24 + 1e-9, 1.0 / 24.0)
    return jd, geom.orbit.position_km(jd), geom.orbit.velocity_km_s(jd)


def _off_grid(geom, n=400, days=DAYS, seed=1):
    rng = np.random.default_rng(seed)
    return geom.jd_start + np.sort(rng.uniform(0.0, days, n))


def test_horizons_icrf_table_reads_back_within_1_km(lissajous, tmp_path):
    jd, pos, vel = _hourly(lissajous)
    f = write_horizons(tmp_path / "sc.csv", jd, _to_icrs(pos), _to_icrs(vel))
    table = read_state_table(f)
    assert (table.fmt, table.frame, table.centre) == ("horizons", "icrs", "ssb")
    orbit = tabulated_orbit(table, lissajous.orbit.sun)
    t = _off_grid(lissajous)
    err = np.linalg.norm(orbit.position_km(t) - lissajous.orbit.position_km(t), axis=-1)
    assert err.max() < 1.0, err.max()
    dv = np.linalg.norm(orbit.velocity_km_s(t) - lissajous.orbit.velocity_km_s(t), axis=-1)
    assert dv.max() < 1e-4  # km/s, the central differences' own error
    body = lissajous.bodies["jupiter"]
    for aberration in (False, True):
        g0, d0 = apparent_direction(body, lissajous.orbit, t, aberration=aberration)
        g1, d1 = apparent_direction(body, orbit, t, aberration=aberration)
        ang = _angle(g0, g1)
        assert ang.max() < 0.01 * ARCMIN
        assert np.abs(d1 - d0).max() < 1.0


def test_sun_centred_ecliptic_table_without_velocities(lissajous, tmp_path):
    """Horizons's own ecliptic (IAU 1976 obliquity), heliocentric, AU-D, no velocities."""
    jd, pos, _ = _hourly(lissajous)
    from astropy.coordinates import get_body_barycentric

    sun = get_body_barycentric("sun", Time(jd, format="jd", scale="tdb")).xyz.to_value(u.km).T
    helio = _horizons_ecliptic(_to_icrs(pos) - sun)
    f = write_horizons(
        tmp_path / "sc.txt",
        jd,
        helio,
        frame="Ecliptic of J2000.0",
        centre="Sun (10)",
        units="AU-D",
    )
    table = read_state_table(f)
    assert (table.frame, table.centre, table.vel_km_s) == ("horizons-ecliptic", "sun", None)
    orbit = tabulated_orbit(table, lissajous.orbit.sun)
    t = _off_grid(lissajous, seed=2)
    err = np.linalg.norm(orbit.position_km(t) - lissajous.orbit.position_km(t), axis=-1)
    assert err.max() < 1.0, err.max()


def test_hourly_interpolation_against_a_denser_table(lissajous, tmp_path):
    """The hourly table's interpolation against a 5-minute table of the same orbit."""
    jd, pos, vel = _hourly(lissajous, days=4.0)
    hourly = tabulated_orbit(
        read_state_table(
            write_state_csv(tmp_path / "h.csv", jd, pos, frame="ecliptic", centre="ssb")
        ),
        lissajous.orbit.sun,
    )
    dense_jd = np.arange(jd[0], jd[-1], 5.0 / 1440.0)
    err = np.linalg.norm(hourly.position_km(dense_jd) - lissajous.orbit.position_km(dense_jd), -1)
    assert err.max() < 1.0, err.max()


def test_netcdf_table(lissajous, tmp_path):
    import xarray as xr

    jd, pos, vel = _hourly(lissajous, days=3.0)
    ds = xr.Dataset(
        {
            "jd_tdb": ("time", jd),
            "position_km": (("time", "xyz"), _to_icrs(pos)),
            "velocity_km_s": (("time", "xyz"), _to_icrs(vel)),
        },
        attrs={"frame": "icrs", "centre": "ssb", "time_scale": "TDB"},
    )
    ds.to_netcdf(tmp_path / "sc.nc", engine="h5netcdf")
    orbit = tabulated_orbit(read_state_table(tmp_path / "sc.nc"), lissajous.orbit.sun)
    t = _off_grid(lissajous, days=3.0)
    err = np.linalg.norm(orbit.position_km(t) - lissajous.orbit.position_km(t), axis=-1)
    assert err.max() < 1.0


def test_scenario_with_a_spacecraft_ephemeris(lissajous, tmp_path):
    """mission.spacecraft_ephemeris replaces the L2 model; the rings and planets follow it."""
    jd, pos, vel = _hourly(lissajous, days=DAYS + 1)
    write_horizons(tmp_path / "sc.csv", jd, _to_icrs(pos), _to_icrs(vel))
    sc = loads(_scenario('spacecraft_ephemeris = "sc.csv"'), str(tmp_path / "s.toml"))
    geom = build_geometry(sc)
    assert geom.ephemeris_attrs()["spacecraft_orbit"] == "ephemeris file"
    assert np.linalg.norm(geom.rings.s - lissajous.rings.s, axis=-1).max() < 1e-8  # rad
    t = _off_grid(lissajous, seed=3)
    g0, _ = lissajous.planet_direction("jupiter", t)
    g1, _ = geom.planet_direction("jupiter", t)
    assert _angle(g0, g1).max() < 0.01 * ARCMIN


def write_observer(path, jd, ra_deg, dec_deg, delta_au, *, time_col="JDTDB", target="Jupiter"):
    head = [
        "*" * 79,
        f"Target body name: {target} (599)                  {{source: DE441}}",
        "Center body name: Test spacecraft (-999)         {source: beaminfer}",
        "Center-site name: BODY CENTER",
        "*" * 79,
        f" {time_col}, , , R.A._(ICRF), DEC__(ICRF), delta, deldot,",
        "*" * 79,
        "$$SOE",
    ]
    rows = []
    for i in range(len(jd)):
        t = f"{jd[i]:.9f}" if time_col.startswith("JD") else jd[i]
        rows.append(f" {t}, , , {ra_deg[i]:.10f}, {dec_deg[i]:.10f}, {delta_au[i]:.16f}, 0.0,")
    path.write_text("\n".join(head + rows + ["$$EOE"]) + "\n")
    return path


def test_observer_table_gives_the_planet_direction(lissajous, tmp_path):
    jd = lissajous.jd_start + np.arange(0.0, DAYS + 1e-9, 1.0 / 24.0)
    g, d = apparent_direction(lissajous.bodies["jupiter"], lissajous.orbit, jd)
    icrs = _to_icrs(g)
    ra = np.degrees(np.arctan2(icrs[:, 1], icrs[:, 0])) % 360.0
    dec = np.degrees(np.arcsin(icrs[:, 2] / np.linalg.norm(icrs, axis=-1)))
    f = write_observer(tmp_path / "obs.csv", jd, ra, dec, d / AU_KM)
    obs = observed_planet(read_observer_table(f))
    assert obs.name == "jupiter"
    t = _off_grid(lissajous, seed=4)
    t = t[t < jd[-1]]
    g0, d0 = apparent_direction(lissajous.bodies["jupiter"], lissajous.orbit, t)
    g1, d1 = obs.direction(t)
    assert _angle(g0, g1).max() < 0.01 * ARCMIN
    assert np.abs(d1 / d0 - 1).max() < 1e-9
    # in a scenario: the table's planet takes its direction from the table
    sc = loads(_scenario('planet_table = "obs.csv"', days=DAYS - 1), str(tmp_path / "s.toml"))
    geom = build_geometry(sc)
    assert "jupiter" in geom.observed and "planet_table_jupiter_sha256" in geom.ephemeris_attrs()
    inside = t < jd[-1] - 1
    g2, _ = geom.planet_direction("jupiter", t[inside])
    assert _angle(g0[inside], g2).max() < 0.01 * ARCMIN


def test_observer_table_in_ut_sexagesimal(tmp_path):
    """Calendar UT dates and sexagesimal RA/Dec are converted (TDB = UT + 65.18 s in 2004)."""
    f = tmp_path / "obs.csv"
    f.write_text(
        "Target body name: Saturn (699)\n"
        " Date__(UT)__HR:MN, , , R.A._(ICRF), DEC__(ICRF), delta, deldot,\n$$SOE\n"
        + "".join(
            f" 2004-May-01 {h:02d}:00, , , 06 30 00.00, -22 30 00.0, 8.5, 1.0,\n" for h in range(6)
        )
        + "$$EOE\n"
    )
    t = read_observer_table(f)
    assert t.target == "saturn"
    jd0 = Time("2004-05-01T00:00:00", scale="utc").tdb.jd
    assert abs(t.jd_tdb[0] - jd0) * 86400 < 1e-3
    assert t.ra_deg[0] == pytest.approx(97.5) and t.dec_deg[0] == pytest.approx(-22.5)
    assert t.distance_km[0] == pytest.approx(8.5 * AU_KM)


def _bad_tables(tmp_path, lissajous):
    jd, pos, vel = _hourly(lissajous, days=DAYS + 1)
    icrs, v = _to_icrs(pos), _to_icrs(vel)
    jd_swapped = jd.copy()
    jd_swapped[[5, 6]] = jd_swapped[[6, 5]]
    short = jd < jd[0] + 5.0
    return {
        "frame": (
            write_horizons(tmp_path / "a.csv", jd, icrs, v, frame="FK4/B1950.0"),
            "reference frame",
        ),
        "time scale": (
            write_horizons(tmp_path / "b.csv", jd, icrs, v, time_col="JDUT"),
            "time scale",
        ),
        "order": (write_horizons(tmp_path / "c.csv", jd_swapped, icrs, v), "not increasing"),
        "span": (
            write_horizons(tmp_path / "d.csv", jd[short], icrs[short], v[short]),
            "covers",
        ),
    }


@pytest.mark.parametrize("case", ["frame", "time scale", "order"])
def test_bad_horizons_tables_are_refused(case, lissajous, tmp_path):
    path, needle = _bad_tables(tmp_path, lissajous)[case]
    with pytest.raises(EphemerisError, match=needle):
        read_state_table(path)


def test_bad_horizons_files_exit_2_and_write_nothing(lissajous, tmp_path):
    """simulate with a bad table: one line naming the problem, exit 2, no output. In this
    process (``beaminfer.cli.main``, as ``python -m beaminfer.cli`` calls it; a fresh
    interpreter per table cost 3 s each, and tests/cli/test_cli_errors.py runs the command
    as a real process)."""
    for case, (path, needle) in _bad_tables(tmp_path, lissajous).items():
        sc = tmp_path / f"s_{case.replace(' ', '_')}.toml"
        sc.write_text(_scenario(f'spacecraft_ephemeris = "{path.name}"'))
        out = tmp_path / f"out_{case.replace(' ', '_')}"
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main(["simulate", str(sc), "--out", str(out)])
        err = stderr.getvalue()
        assert code == 2, (case, err)
        assert needle in err and err.strip().count("\n") == 0, (case, err)
        assert not out.exists()


def test_plain_table_must_state_frame_centre_and_scale(tmp_path):
    rows = "jd_tdb, x_km, y_km, z_km\n" + "".join(f"{2453126.5 + i}, 1, 2, 3\n" for i in range(5))
    for head, needle in (
        ("# centre: ssb\n# time_scale: TDB\n", "frame is not stated"),
        ("# frame: icrs\n# time_scale: TDB\n", "centre is not stated"),
        ("# frame: icrs\n# centre: ssb\n# time_scale: UTC\n", "time scale"),
        ("# frame: galactic\n# centre: ssb\n# time_scale: TDB\n", "frame 'galactic'"),
    ):
        f = tmp_path / "t.csv"
        f.write_text(head + rows)
        with pytest.raises(EphemerisError, match=needle):
            read_state_table(f)


def test_spacecraft_table_outside_its_span_is_an_error(lissajous, tmp_path):
    jd, pos, _ = _hourly(lissajous, days=2.0)
    f = write_state_csv(tmp_path / "t.csv", jd, pos, frame="ecliptic", centre="ssb")
    sun = tabulate_body("sun", jd[0], jd[-1] + 5)
    orbit = tabulated_orbit(read_state_table(f), sun)
    with pytest.raises(EphemerisError, match="covers"):
        orbit.position_km(jd[-1] + 1.0)


def test_the_scenario_text_carries_the_table_to_workers(lissajous, tmp_path, monkeypatch):
    """validate's and campaign's workers rebuild the scenario from its text, elsewhere:
    the relative mission.spacecraft_ephemeris was made absolute, the same orbit follows."""
    jd, pos, vel = _hourly(lissajous, days=DAYS + 1)
    (tmp_path / "orbit").mkdir()
    write_horizons(tmp_path / "orbit" / "sc.csv", jd, _to_icrs(pos), _to_icrs(vel))
    sc = loads(_scenario('spacecraft_ephemeris = "orbit/sc.csv"'), str(tmp_path / "s.toml"))
    elsewhere = tmp_path / "worker"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    geom = build_geometry(loads(sc.text, "<ensemble scenario>"))
    assert geom.ephemeris_attrs()["spacecraft_ephemeris"] == "sc.csv"
    t = _off_grid(lissajous, seed=5)
    g0, _ = lissajous.planet_direction("jupiter", t)
    g1, _ = geom.planet_direction("jupiter", t)
    assert _angle(g0, g1).max() < 0.01 * ARCMIN
