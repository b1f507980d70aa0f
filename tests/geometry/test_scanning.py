"""One scanning law and one L2 orbit: the simulator's rings, the straylight and CMB circles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.config.scenario import ScanLaw
from beaminfer.geometry import circles
from beaminfer.geometry.ephemeris import (
    L2_ORIGIN_BODY,
    Orbit,
    l2_orbit_position_km,
    tabulate_body,
)
from beaminfer.geometry.frames import telescope_frame
from beaminfer.geometry.scanning import (
    antisolar_axes,
    fixed_step_axes,
    precess,
    ring_basis,
    spin_axes,
)
from beaminfer.studies.cmb.scan import scan_circles
from beaminfer.studies.straylight.scan_simple import SimpleScan

NORTH = np.array([0.0, 0.0, 1.0])
JD0 = 2455056.5  # 2009-08-13 TDB


@pytest.fixture(scope="module")
def orbit():
    return Orbit(tabulate_body("sun", JD0, JD0 + 40), tabulate_body(L2_ORIGIN_BODY, JD0, JD0 + 40))


def test_l2_orbit_formula():
    rng = np.random.default_rng(2)
    sun = rng.normal(0, 1e6, (6, 3))
    emb = sun + rng.normal(0, 1.5e8, (6, 3)) * [1, 1, 1e-4]
    ph = rng.uniform(0, 2 * np.pi, 6)
    u_x = (emb - sun) / np.linalg.norm(emb - sun, axis=1, keepdims=True)
    u_y = np.cross(NORTH, u_x)
    at_l2 = l2_orbit_position_km(sun, emb, 1.5e6)
    np.testing.assert_allclose(at_l2, emb + 1.5e6 * u_x, rtol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(at_l2 - emb, axis=1), 1.5e6, rtol=1e-12)
    liss = l2_orbit_position_km(sun, emb, 1.5e6, 3e5, 2e5, ph)
    expect = at_l2 + 3e5 * np.sin(ph)[:, None] * u_y + 2e5 * np.cos(ph)[:, None] * NORTH
    np.testing.assert_allclose(liss, expect, rtol=1e-14)


def test_precession_amplitude_and_phase_origin():
    a = antisolar_axes(np.array([[0.6, -0.8, 0.01]] * 3))
    assert a[0, 2] == 0.0 and np.linalg.norm(a[0]) == pytest.approx(1.0, abs=1e-16)
    law = ScanLaw(precession_amplitude_deg=10.0, precession_period_days=4.0)
    s = precess(a, law, np.array([0.0, 1.0, 2.0]))  # psi = 0, 90, 180 deg
    np.testing.assert_allclose(np.rad2deg(np.arccos(s @ a[0])), 10.0, rtol=1e-12)
    b = math.radians(10.0)
    np.testing.assert_allclose(s[0], math.cos(b) * a[0] + math.sin(b) * NORTH, atol=1e-15)
    np.testing.assert_allclose(
        s[1], math.cos(b) * a[0] + math.sin(b) * np.cross(a[0], NORTH), atol=1e-15
    )
    np.testing.assert_allclose(s[2], math.cos(b) * a[0] - math.sin(b) * NORTH, atol=1e-15)
    unit = a / np.linalg.norm(a, axis=1, keepdims=True)
    np.testing.assert_array_equal(precess(a, ScanLaw(), np.zeros(3)), unit)


def test_straylight_precession_phase_is_a_quarter_turn_of_the_law():
    """SimpleScan's psi_0 counts from z x a: the law's psi_0 - 90 deg, same axes."""
    scan = SimpleScan(
        duration_days=3.0, ring_hours=6.0, precession_deg=10.0, precession_phase_deg=40.0
    )
    lon = np.linspace(0.0, 0.3, scan.n_rings)
    sun = -np.stack([np.cos(lon), np.sin(lon), np.full_like(lon, 2e-5)], axis=1)
    sun /= np.linalg.norm(sun, axis=1, keepdims=True)
    a = -sun.copy()
    a[:, 2] = 0.0
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    psi = 2 * np.pi * np.arange(scan.n_rings) * 0.25 / 182.625 + math.radians(40.0)
    b = math.radians(10.0)
    e1 = np.cross(NORTH, a)
    expect = math.cos(b) * a + math.sin(b) * (
        np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * NORTH
    )
    np.testing.assert_allclose(scan.spin_axes(sun), expect, atol=2e-16)


@pytest.mark.parametrize("precession_deg", [0.0, 10.0])
def test_straylight_axes_are_the_simulators_law(orbit, precession_deg):
    scan = SimpleScan(duration_days=30.0, ring_hours=6.0, precession_deg=precession_deg)
    k = np.arange(scan.n_rings)
    rings = spin_axes(scan.law, orbit, JD0, k)
    s = scan.spin_axes(-orbit.antisolar_unit(rings.jd_start))
    # the same law; only t (ring number x period against a Julian-date difference) differs
    np.testing.assert_allclose(s, rings.s, rtol=0, atol=1e-12)
    basis = scan.ring_bases(s)
    np.testing.assert_allclose(basis[:, 1], rings.e1, atol=1e-12)
    np.testing.assert_allclose(basis[:, 2], rings.e2, atol=1e-12)


def test_fixed_step_law_starts_from_the_antisolar_longitude(orbit):
    law = ScanLaw(spin_axis_law="fixed_step", repointing_step_arcmin=2.5)
    rings = spin_axes(law, orbit, JD0, np.arange(5))
    a0 = orbit.antisolar_unit(np.array([JD0]))[0]
    expect = fixed_step_axes(math.atan2(a0[1], a0[0]), np.arange(5), 2.5)
    np.testing.assert_array_equal(rings.s, expect / np.linalg.norm(expect, axis=1, keepdims=True))
    step = np.rad2deg(np.arccos(np.sum(rings.s[1:] * rings.s[:-1], axis=1))) * 60
    np.testing.assert_allclose(step, 2.5, rtol=1e-6)


def test_circle_frames_are_the_telescope_frame():
    rng = np.random.default_rng(5)
    s = rng.normal(size=(4, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    alpha = math.radians(80.0)
    phi = circles.spin_phases(circles.samples_per_circle(alpha, 60.0))
    assert phi.size == round(360 * np.sin(alpha)) and phi[0] == 0.0
    e1, e2 = ring_basis(s)
    ref = telescope_frame(s[:, None], e1[:, None], e2[:, None], alpha, phi)
    for got, want in zip(circles.circle_frames(s, alpha, phi), ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_cmb_circles_are_the_fixed_step_law_with_phase_from_north():
    s = scan_circles(alpha_deg=80.0, n_circles=3, spin_step_arcmin=2.5, lon0_deg=30.0)
    assert s.n_samples == 3 * circles.samples_per_circle(math.radians(80.0), 5.0) == 3 * 4254
    alpha = math.radians(80.0)
    omega = np.deg2rad(s.spin_phase_deg)
    for k in range(3):
        lon = math.radians(30.0) + k * math.radians(2.5 / 60)
        spin = np.array([math.cos(lon), math.sin(lon), 0.0])
        sel = s.circle == k
        w = np.cos(omega[sel])[:, None] * NORTH + np.sin(omega[sel])[:, None] * np.cross(
            spin, NORTH
        )
        np.testing.assert_allclose(
            s.z_t[sel], math.cos(alpha) * spin + math.sin(alpha) * w, atol=1e-15
        )
        x = spin - (s.z_t[sel] @ spin)[:, None] * s.z_t[sel]
        np.testing.assert_allclose(s.x_t[sel], x / np.linalg.norm(x, axis=1)[:, None], atol=1e-15)
        np.testing.assert_allclose(s.y_t[sel], np.cross(s.z_t[sel], s.x_t[sel]), atol=1e-15)
        assert s.z_t[sel][0, 2] == pytest.approx(math.sin(alpha))  # omega = 0: northern side
