"""Geometry against independent astropy computations and analytic identities."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.geometry.frames import pointing_jacobian, rotate_small, telescope_frame
from beaminfer.geometry.scanning import ring_basis


def _astropy_apparent(name, jd, l2_km=1.5e6):
    """Planet direction/distance from L2 by astropy alone (frames, bodies, light time)."""
    import astropy.units as u
    from astropy.constants import c
    from astropy.coordinates import (
        ICRS,
        BarycentricMeanEcliptic,
        CartesianRepresentation,
        get_body_barycentric,
    )
    from astropy.time import Time

    t = Time(jd, format="jd", scale="tdb")
    sun = get_body_barycentric("sun", t)
    emb = get_body_barycentric("earth-moon-barycenter", t)
    rel = emb - sun
    sc = emb + rel / rel.norm() * (l2_km * u.km)
    d = (get_body_barycentric(name, t) - sc).norm()
    for _ in range(4):
        d = (get_body_barycentric(name, t - d / c) - sc).norm()
    vec = get_body_barycentric(name, t - d / c) - sc

    def ecl(v: CartesianRepresentation):
        e = ICRS(v).transform_to(BarycentricMeanEcliptic()).cartesian
        return np.array([e.x.to_value(u.km), e.y.to_value(u.km), e.z.to_value(u.km)])

    anti = ecl(sc - sun)
    return ecl(vec) / d.to_value(u.km), d.to_value(u.km), anti / np.linalg.norm(anti)


def test_frame_orthonormal_and_xt_parallel_to_spin_axis():
    s = np.array([0.3, -0.95, 0.0])
    s /= np.linalg.norm(s)
    e1, e2 = ring_basis(s)
    phi = np.linspace(0, 2 * np.pi, 7)
    for alpha in (math.radians(90), math.radians(85), math.radians(80)):
        x, y, z = telescope_frame(s, e1, e2, alpha, phi)
        for a, b in ((x, x), (y, y), (z, z)):
            np.testing.assert_allclose(np.sum(a * b, -1), 1.0, atol=1e-14)
        for a, b in ((x, y), (x, z), (y, z)):
            np.testing.assert_allclose(np.sum(a * b, -1), 0.0, atol=1e-14)
        np.testing.assert_allclose(np.cross(z, x), y, atol=1e-14)  # y_T = z_T x x_T
        np.testing.assert_allclose(np.sum(z * s, -1), math.cos(alpha), atol=1e-14)
        # x_T points towards s: the unit vector of s minus its component along p
        proj = s - np.sum(s * z, -1)[:, None] * z
        np.testing.assert_allclose(x, proj / np.linalg.norm(proj, axis=-1)[:, None], atol=1e-13)
    x, _, _ = telescope_frame(s, e1, e2, math.pi / 2, phi)
    np.testing.assert_allclose(x, np.broadcast_to(s, x.shape), atol=1e-15)


@pytest.mark.parametrize("planet", ["jupiter", "saturn"])
def test_planet_direction_and_distance_match_astropy(paper_geometry, planet):
    from beaminfer.geometry.ephemeris import apparent_direction

    geom = paper_geometry
    rings = [10, 1500, 3000]
    jd = geom.rings.jd_start[rings] + 0.0417
    g, d = apparent_direction(geom.bodies[planet], geom.orbit, jd)
    for i, k in enumerate(rings):
        g_ref, d_ref, anti = _astropy_apparent(planet, jd[i])
        assert abs(d[i] / d_ref - 1) < 1e-6
        # angle from the spin axis (anti-solar direction in the ecliptic at the ring start)
        s = geom.rings.s[k]
        a_ref = anti.copy()
        a_ref[2] = 0
        _, _, anti0 = _astropy_apparent(planet, geom.rings.jd_start[k])
        anti0[2] = 0
        anti0 /= np.linalg.norm(anti0)
        assert np.arccos(np.clip(s @ anti0, -1, 1)) < 1e-6
        ang = math.acos(np.clip(g[i] @ s, -1, 1))
        ang_ref = math.acos(np.clip(g_ref @ anti0, -1, 1))
        assert abs(ang - ang_ref) < 1e-6


def test_parallax_from_l2_is_resolved(paper_geometry):
    """Directions from L2 differ from the barycentric ones by degrees (DESIGN.md)."""
    from beaminfer.geometry.ephemeris import apparent_direction

    geom = paper_geometry
    jd = geom.rings.jd_start[[100]]
    g, _ = apparent_direction(geom.bodies["jupiter"], geom.orbit, jd)
    bary = geom.bodies["jupiter"].position_km(jd)
    bary /= np.linalg.norm(bary)
    assert math.degrees(math.acos(g[0] @ bary[0])) > 1.0


def test_pointing_jacobian_matches_exact_rotation():
    rng = np.random.default_rng(3)
    s = np.array([1.0, 0.0, 0.0])
    e1, e2 = ring_basis(s)
    x, y, z = telescope_frame(s, e1, e2, math.radians(85), 0.7)
    g = z + 0.05 * x - 0.07 * y
    g /= np.linalg.norm(g)
    jx1, jx2, jy1, jy2 = pointing_jacobian(g, x, y, e1, e2)
    d = rng.normal(0, 3e-4, 2)
    omega = d[0] * e2 - d[1] * e1
    # the rotation moves the spin axis by d1 e1 + d2 e2
    np.testing.assert_allclose(rotate_small(s, omega), s + d[0] * e1 + d[1] * e2, atol=1e-6)
    x2, y2 = rotate_small(x, omega), rotate_small(y, omega)
    np.testing.assert_allclose(g @ x2, g @ x + jx1 * d[0] + jx2 * d[1], atol=1e-6)
    np.testing.assert_allclose(g @ y2, g @ y + jy1 * d[0] + jy2 * d[1], atol=1e-6)
