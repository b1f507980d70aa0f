"""JPL DE kernels offline (issue 30): ``ephemeris = "de421"`` from the skyfield-data wheel,
checked against skyfield reading the same kernel."""

from __future__ import annotations

import numpy as np
import pytest

from beaminfer.constants import SPEED_OF_LIGHT_KM_S
from beaminfer.errors import ScenarioError
from beaminfer.geometry.ephemeris import (
    apparent_direction,
    icrs_to_ecliptic_matrix,
    kernel_path,
    tabulate_body,
)

skyfield_api = pytest.importorskip("skyfield.api")
pytest.importorskip("skyfield_data")
pytest.importorskip("jplephem")

AU_KM = 149597870.7
ARCSEC = np.radians(1.0 / 3600.0)


def _angle(a, b):
    """Angle between unit vectors (rad), from the chord: exact near 0, unlike arccos."""
    return 2.0 * np.arcsin(np.linalg.norm(a - b, axis=-1) / 2.0)


class _Observer:
    """A spacecraft at given barycentric ecliptic positions, one per time."""

    def __init__(self, pos_km):
        self.pos_km = pos_km

    def position_km(self, jd_tdb):
        return self.pos_km


@pytest.mark.parametrize("planet,target", [("jupiter", "jupiter barycenter"), ("saturn", 6)])
def test_de421_direction_and_light_time_match_skyfield(planet, target):
    from skyfield.positionlib import Barycentric

    kernel = skyfield_api.load_file(kernel_path("de421"))
    ts = skyfield_api.load.timescale(builtin=True)
    rng = np.random.default_rng(7)
    jd = np.sort(2455000.5 + rng.uniform(0.0, 1500.0, 12))  # 2009-2013, Planck's mission
    t = ts.tdb_jd(jd)
    # an observer near L2: the Earth's barycentric position plus 1.5e6 km, a random direction
    earth = kernel["earth"].at(t).position.km
    off = rng.normal(size=(3, jd.size))
    obs_icrs_km = earth + 1.5e6 * off / np.linalg.norm(off, axis=0)
    ref = Barycentric(obs_icrs_km / AU_KM, np.zeros_like(obs_icrs_km), t=t).observe(kernel[target])
    g_ref = ref.position.km / np.linalg.norm(ref.position.km, axis=0)
    lt_ref_s = ref.light_time * 86400.0
    kernel.close()

    rot = icrs_to_ecliptic_matrix()
    body = tabulate_body(planet, jd[0], jd[-1], "de421")
    g, dist = apparent_direction(body, _Observer((rot @ obs_icrs_km).T), jd)
    g_icrs = g @ rot  # back to ICRS: rot is orthogonal
    ang = _angle(g_icrs, g_ref.T)
    assert ang.max() < 0.01 * ARCSEC, ang.max() / ARCSEC
    assert np.abs(dist / SPEED_OF_LIGHT_KM_S - lt_ref_s).max() < 1e-3


def test_de421_by_name_is_the_wheel_kernel_and_differs_from_builtin():
    import skyfield_data

    path = kernel_path("DE421")
    assert path.endswith("de421.bsp") and skyfield_data.__name__ in path.replace("/", ".")
    a = tabulate_body("jupiter", 2455000.5, 2455002.5, "de421")
    b = tabulate_body("jupiter", 2455000.5, 2455002.5, path)
    assert np.array_equal(a.pos_km, b.pos_km)
    c = tabulate_body("jupiter", 2455000.5, 2455002.5, "builtin")
    assert np.linalg.norm(a.pos_km - c.pos_km, axis=-1).max() > 100.0  # km: not the builtin


def test_a_kernel_no_package_ships_names_the_fix():
    with pytest.raises(ScenarioError, match="does not ship de999.bsp"):
        kernel_path("de999")
    with pytest.raises(ScenarioError, match="not found"):
        kernel_path("no/such/kernel.bsp")
