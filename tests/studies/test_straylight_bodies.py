"""Sun, Earth and Moon from L2 against an independent ERFA computation."""

import astropy.units as u
import erfa
import numpy as np
import pytest
from astropy.coordinates import BarycentricMeanEcliptic, CartesianRepresentation, SkyCoord
from astropy.time import Time

from beaminfer.constants import AU_KM
from beaminfer.errors import ScenarioError
from beaminfer.studies.straylight.bodies import (
    Body,
    default_bodies,
    disc_solid_angle_sr,
    icrs_to_ecliptic_matrix,
    l2_position_km,
    view_bodies,
)

TIMES = (
    Time("2009-08-13T00:00:00", scale="tdb") + np.array([0.0, 37.3, 101.9, 200.0, 333.3]) * u.day
)


def _erfa_positions_km(times):
    """Barycentric Sun, Earth, Moon, Earth-Moon barycentre (km, mean ecliptic J2000) from ERFA.

    epv00 (Earth heliocentric and barycentric), moon98 (geocentric Moon), plan94 body 3
    (heliocentric Earth-Moon barycentre, astropy's built-in one), ecm06 at J2000 TT
    (ICRS -> mean ecliptic and equinox of J2000, with frame bias).
    """
    jd1, jd2 = times.tdb.jd1, times.tdb.jd2
    helio, bary = erfa.epv00(jd1, jd2)
    moon_geo = erfa.moon98(jd1, jd2)
    rot = erfa.ecm06(2451545.0, 0.0)
    earth = bary["p"] * AU_KM
    sun = (bary["p"] - helio["p"]) * AU_KM
    moon = earth + moon_geo["p"] * AU_KM
    emb = sun + erfa.plan94(jd1, jd2, 3)["p"] * AU_KM
    pos = {"sun": sun, "earth": earth, "moon": moon, "emb": emb}
    return {k: v @ rot.T for k, v in pos.items()}


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_ecliptic_rotation_is_erfa_ecm06_at_j2000():
    np.testing.assert_allclose(icrs_to_ecliptic_matrix(), erfa.ecm06(2451545.0, 0.0), atol=1e-14)


def test_directions_and_distances_match_erfa():
    ref = _erfa_positions_km(TIMES)
    s2b = ref["emb"] - ref["sun"]  # L2 lies beyond the Earth-Moon barycentre
    sc_ref = ref["emb"] + 1.5e6 * s2b / np.linalg.norm(s2b, axis=1, keepdims=True)
    sc = l2_position_km(TIMES)
    assert np.max(np.linalg.norm(sc - sc_ref, axis=1)) < 1e-3  # km
    views = view_bodies(sc, TIMES)
    for name, v in views.items():
        rel = ref[name] - sc_ref
        d = np.linalg.norm(rel, axis=1)
        assert np.max(_angle(v.direction, rel)) < 1e-6, name
        np.testing.assert_allclose(v.distance_km, d, rtol=1e-9)
        r = v.body.radius_km
        np.testing.assert_allclose(v.solid_angle_sr, 2 * np.pi * (1 - np.sqrt(1 - (r / d) ** 2)))


def test_directions_match_an_astropy_skycoord_path():
    """Same geometry through SkyCoord: ecliptic vectors back to ICRS and out again."""
    from astropy.coordinates import get_body_barycentric

    sc = l2_position_km(TIMES)
    views = view_bodies(sc, TIMES)
    sc_icrs = SkyCoord(
        CartesianRepresentation(sc.T * u.km), frame=BarycentricMeanEcliptic(equinox="J2000")
    ).icrs.cartesian.xyz.to_value(u.km)
    for name in ("sun", "moon"):
        rel_icrs = get_body_barycentric(name, TIMES).xyz.to_value(u.km) - sc_icrs
        back = SkyCoord(CartesianRepresentation(rel_icrs * u.km), frame="icrs").transform_to(
            BarycentricMeanEcliptic(equinox="J2000")
        )
        vec = back.cartesian.xyz.to_value(u.km).T
        assert np.max(_angle(views[name].direction, vec)) < 1e-6


def test_l2_is_the_simulators_orbit():
    """The straylight spacecraft is geometry's L2 model on the same ephemeris as the simulator."""
    from beaminfer.geometry.ephemeris import L2_ORIGIN_BODY, Orbit, tabulate_body

    jd = TIMES.tdb.jd
    orbit = Orbit(
        tabulate_body("sun", jd[0], jd[-1]),
        tabulate_body(L2_ORIGIN_BODY, jd[0], jd[-1]),
        l2_distance_km=1.2e6,
    )
    # the simulator's tables are splines of the same ephemeris: < 10 km apart
    assert np.max(np.linalg.norm(l2_position_km(TIMES, 1.2e6) - orbit.position_km(jd), axis=1)) < 10


def test_geometry_of_l2():
    sc = l2_position_km(TIMES)
    views = view_bodies(sc, TIMES)
    sun, earth, moon = views["sun"], views["earth"], views["moon"]
    emb = _erfa_positions_km(TIMES)["emb"] - sc
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.5e6, rtol=1e-12)
    assert np.max(_angle(sun.direction, emb)) < 1e-9  # on the Sun-barycentre line
    # the Earth: 4700 km from the barycentre (plus plan94's < 3000 km against epv00)
    assert np.all(np.abs(earth.distance_km - 1.5e6) < 8e3)
    assert np.all(_angle(sun.direction, earth.direction) < 8e3 / 1.5e6)
    assert np.all(np.abs(sun.distance_km / (AU_KM + 1.5e6) - 1) < 0.02)
    assert np.all(_angle(moon.direction, earth.direction) < np.arcsin(4.07e5 / 1.09e6))
    assert np.all(np.abs(moon.distance_km - 1.5e6) < 4.1e5)
    # the Sun's disc from L2: 0.26 deg radius
    assert np.all(np.abs(np.sqrt(sun.solid_angle_sr / np.pi) / np.deg2rad(0.264) - 1) < 0.03)


def test_light_time_barely_moves_the_sun():
    sc = l2_position_km(TIMES)
    geo = view_bodies(sc, TIMES, [default_bodies()[0]])["sun"]
    lt = view_bodies(sc, TIMES, [default_bodies()[0]], light_time=True)["sun"]
    shift_arcsec = np.rad2deg(_angle(geo.direction, lt.direction)) * 3600
    # the Sun moves about the barycentre by ~13 m/s: 500 s of light time, < 0.1 arcsec
    assert np.all(shift_arcsec < 0.1)
    assert np.all(np.abs(lt.distance_km - geo.distance_km) < 50.0)


def test_solid_angle_of_a_disc():
    assert disc_solid_angle_sr(1.0, 2.0) == pytest.approx(2 * np.pi * (1 - np.cos(np.pi / 6)))
    assert disc_solid_angle_sr(1.0, 1e4) == pytest.approx(np.pi * 1e-8, rel=1e-8)
    with pytest.raises(ScenarioError, match="inside"):
        disc_solid_angle_sr(2.0, 1.0)


def test_bodies_and_temperatures():
    sun, earth, moon = default_bodies(moon=220.0)
    assert (sun.temperature_k, earth.temperature_k, moon.temperature_k) == (6000, 300, 220)
    assert (sun.radius_km, earth.radius_km, moon.radius_km) == (695700.0, 6371.0, 1737.4)
    with pytest.raises(ScenarioError, match="unknown body 'mars'"):
        default_bodies(mars=200.0)
    with pytest.raises(ScenarioError, match="unknown body 'venus'"):
        view_bodies(l2_position_km(TIMES), TIMES, [Body("venus", 6051.8, 700.0)])
    with pytest.raises(ScenarioError, match="temperature_k"):
        Body("sun", 695700.0, -1.0)
