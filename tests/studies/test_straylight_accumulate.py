"""Eq. 2 straylight TOD, beam frames, scanning and the averaged maps."""

import healpy as hp
import numpy as np
import pytest
from scipy.integrate import quad

from beaminfer.studies.straylight.accumulate import (
    StraylightMaps,
    beam_frame_matrix,
    beam_frames,
    simulate_straylight,
    straylight_tod_k,
)
from beaminfer.studies.straylight.bodies import (
    default_bodies,
    disc_solid_angle_sr,
    l2_position_km,
    view_bodies,
)
from beaminfer.studies.straylight.pattern import ParametricPattern
from beaminfer.studies.straylight.scan_simple import SimpleScan

X_STAR, Y_STAR = -5.76035e-2, 7.91971e-2
SIGMA = np.deg2rad(33.0 / 60.0) / np.sqrt(8 * np.log(2))
# a coarse year: 6-hour rings, one sample per 30' (1461 rings x 709 samples)
COARSE = {"ring_hours": 6.0, "sample_arcmin": 30.0}


def _floor_pattern(level_db):
    return ParametricPattern(
        near_level_db=None,
        lobes=(),
        forward_floor_db=level_db,
        back_floor_db=level_db,
        antispill_level_db=None,
    )


def _gauss_integral():
    return 2 * np.pi * quad(lambda t: np.exp(-0.5 * (t / SIGMA) ** 2) * np.sin(t), 0, 20 * SIGMA)[0]


def _random_frames(n, seed=1):
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 2] *= -1
    return q[:, :, 0], q[:, :, 1], q[:, :, 2]


def test_beam_frame_matrix_follows_the_paper_convention():
    m = beam_frame_matrix(X_STAR, Y_STAR)
    np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-15)
    assert np.linalg.det(m) == pytest.approx(1.0)
    b = np.array([X_STAR, Y_STAR, np.sqrt(1 - X_STAR**2 - Y_STAR**2)])
    np.testing.assert_allclose(m[:, 2], b, atol=1e-15)  # z_b is the beam centre
    axis = np.array([-Y_STAR, X_STAR, 0.0]) / np.hypot(X_STAR, Y_STAR)
    np.testing.assert_allclose(m @ axis, axis, atol=1e-15)  # rotation about p x b
    assert np.rad2deg(np.arccos(m[2, 2])) == pytest.approx(5.62, abs=0.005)
    np.testing.assert_array_equal(beam_frame_matrix(0.0, 0.0), np.eye(3))


def test_body_on_the_beam_axis_gives_eq2_peak():
    pattern = _floor_pattern(-300.0)
    norm = pattern.integral_4pi()
    frames = _random_frames(50)
    omega = disc_solid_angle_sr(71492.0, 6.3e8)  # Jupiter at 4.2 AU
    tod = straylight_tod_k(pattern.gain_dircos, norm, frames, frames[2], omega, 152.0)
    # Eq. 2 peak: T_b pi R^2 / d^2 / Omega_beam, Omega_beam = 2 pi sigma^2 on the sphere
    expected = 152.0 * np.pi * (71492.0 / 6.3e8) ** 2 / _gauss_integral()
    np.testing.assert_allclose(tod, expected, rtol=1e-6)


def test_known_floor_gives_the_analytic_contamination():
    level = 1e-10
    pattern = _floor_pattern(-100.0)
    scan = SimpleScan(duration_days=3.0, **COARSE)
    maps = simulate_straylight(pattern, scan, nside=32, n_workers=1)
    assert maps.n_samples == scan.n_rings * scan.n_per_ring == maps.hits.sum()
    times = scan.ring_times()
    views = view_bodies(l2_position_km(times), times)
    norm = _gauss_integral() + 4 * np.pi * level
    seen = maps.hits > 0
    for body in default_bodies():
        expect = body.temperature_k * views[body.name].solid_angle_sr * level / norm
        m = maps.mean_map(body.name)[seen]
        # each pixel averages rings: its value lies within the rings' range, and the
        # mean over all samples (equal samples per ring) is the rings' mean
        assert np.all(m >= expect.min() * (1 - 1e-9)) and np.all(m <= expect.max() * (1 + 1e-9))
        all_mean = maps.sums_k[body.name].sum() / maps.n_samples
        assert all_mean == pytest.approx(expect.mean(), rel=1e-10)
    sun_uk = maps.mean_map("sun")[seen].mean() * 1e6
    # the Sun 1.0135 AU from the Earth in mid August, 1.5e6 km further from L2
    omega_sun = np.pi * (695700.0 / (1.0135 * 1.495978707e8 + 1.5e6)) ** 2
    assert sun_uk == pytest.approx(
        6000 * omega_sun * 1e-10 / (2 * np.pi * SIGMA**2) * 1e6, rel=3e-3
    )
    total = sum(maps.mean_map(b.name)[seen] for b in default_bodies())
    np.testing.assert_allclose(maps.mean_map("total")[seen], total, rtol=1e-12)
    assert np.all(maps.mean_map("total")[~seen] == hp.UNSEEN)


def _sun_in_beam_frame(scan):
    times = scan.ring_times()
    sc = l2_position_km(times)
    sun = view_bodies(sc, times)["sun"].direction
    frames = beam_frames(
        *scan.telescope_frames(scan.spin_axes(sun)), beam_frame_matrix(X_STAR, Y_STAR)
    )
    x, y, z = (np.einsum("bnk,bk->bn", f, sun) for f in frames)
    return np.arctan2(np.hypot(x, y), z), np.mod(np.arctan2(y, x), 2 * np.pi)


def test_simple_scan_keeps_the_sun_fixed_in_the_beam_frame():
    scan = SimpleScan(duration_days=2.0, **COARSE)
    theta, phi = _sun_in_beam_frame(scan)
    a = np.deg2rad(scan.alpha_deg)
    bz = np.sqrt(1 - X_STAR**2 - Y_STAR**2)
    # Sun = -s, s = (sin a, 0, cos a) in telescope coordinates
    theta_expected = np.arccos(-(X_STAR * np.sin(a) + bz * np.cos(a)))
    # the spin axis lies in the ecliptic; seen from L2 beyond the Earth-Moon barycentre the
    # Sun leaves it by up to 2.4e-5 rad over a year (the Moon's pull on the barycentre)
    np.testing.assert_allclose(theta, theta_expected, atol=3e-5)
    assert np.rad2deg(theta_expected) == pytest.approx(96.6, abs=0.1)
    assert np.all(np.abs(np.rad2deg(phi) - 180.0) < 6.0)  # the antispillover side


def test_precessing_spin_axis_stays_10_deg_from_anti_sun():
    scan = SimpleScan(duration_days=200.0, precession_deg=10.0, **COARSE)
    times = scan.ring_times()
    sun = view_bodies(l2_position_km(times), times)["sun"].direction
    s = scan.spin_axes(sun)
    anti = -sun
    anti[:, 2] = 0
    anti /= np.linalg.norm(anti, axis=1, keepdims=True)
    ang = np.rad2deg(np.arccos(np.clip(np.sum(s * anti, axis=1), -1, 1)))
    np.testing.assert_allclose(ang, 10.0, atol=1e-9)
    assert np.rad2deg(np.arcsin(s[:, 2])).max() == pytest.approx(10.0, abs=0.01)
    simple = SimpleScan(**COARSE).spin_axes(sun)
    assert np.max(np.abs(simple[:, 2])) == 0.0
    # anti-solar to the Sun's ecliptic latitude seen from L2 (a few arcsec)
    assert np.max(np.arccos(np.clip(np.sum(simple * -sun, axis=1), -1, 1))) < 1e-4
    theta, _ = _sun_in_beam_frame(scan)
    assert 80.0 < np.rad2deg(theta).min() < 90.0 and 103.0 < np.rad2deg(theta).max() < 110.0


@pytest.mark.parametrize("precession_deg", [0.0, 10.0])
def test_default_pattern_is_sub_uk_and_scales_with_the_level(precession_deg):
    scan = SimpleScan(precession_deg=precession_deg, **COARSE)
    p = ParametricPattern()
    maps = simulate_straylight(p, scan, nside=32)
    assert maps.summary()["observed_sky_fraction"] > 0.98
    peak = maps.summary()["maps"]["total"]["max_k"]
    assert 0.05e-6 < peak < 1e-6
    up = p.scaled(10.0)
    maps_up = simulate_straylight(up, scan, nside=32)
    seen = maps.hits > 0
    ratio = maps_up.mean_map("total")[seen] / maps.mean_map("total")[seen]
    np.testing.assert_allclose(ratio, 10 * p.integral_4pi() / up.integral_4pi(), rtol=1e-9)
    sun = maps.mean_map("sun")[seen]
    if precession_deg == 0.0:  # a constant Sun, modulated by (d_max / d_min)^2 = 1.069
        assert 1.05 < sun.max() / sun.min() < 1.075


def test_map_accumulator_bins_and_merges():
    a = StraylightMaps.empty(1, ("sun", "moon"))
    a.add(np.array([0, 0, 5]), {"sun": np.array([1.0, 3.0, 2.0]), "moon": np.zeros(3)})
    b = StraylightMaps.empty(1, ("sun", "moon"))
    b.add(np.array([5]), {"sun": np.array([4.0]), "moon": np.array([1.0])})
    a.merge(b)
    assert list(a.hits[[0, 5]]) == [2, 2] and a.hits.sum() == 4
    m = a.mean_map("sun")
    assert (m[0], m[5]) == (2.0, 3.0) and np.all(m[[1, 2, 3, 4, 6]] == hp.UNSEEN)
    assert a.mean_map("total")[5] == 3.5 and a.tod_max_k["total"] == 5.0
    with pytest.raises(Exception, match="no straylight map 'earth'"):
        a.mean_map("earth")


def test_threads_do_not_change_the_result():
    scan = SimpleScan(duration_days=5.0, precession_deg=10.0, **COARSE)
    p = ParametricPattern()
    one = simulate_straylight(p, scan, nside=16, n_workers=1, block_rings=3)
    two = simulate_straylight(p, scan, nside=16, n_workers=2, block_rings=2)
    np.testing.assert_array_equal(one.hits, two.hits)
    np.testing.assert_allclose(one.sums_k["total"], two.sums_k["total"], rtol=1e-12)


def test_ring_path_equals_the_per_sample_eq2():
    """The driver's per-ring algebra against Eq. 2 on explicit per-sample beam frames."""
    scan = SimpleScan(duration_days=1.0, precession_deg=10.0, precession_phase_deg=40.0, **COARSE)
    p = ParametricPattern()
    maps = simulate_straylight(p, scan, nside=8, n_workers=1)
    times = scan.ring_times()
    views = view_bodies(l2_position_km(times), times)
    spins = scan.spin_axes(views["sun"].direction)
    # telescope frame straight from its definition: z_T = p, x_T = unit(s - (s.p) p)
    w = np.arange(scan.n_per_ring) * 2 * np.pi / scan.n_per_ring
    a = np.deg2rad(scan.alpha_deg)
    north = np.array([0.0, 0.0, 1.0])
    norm = p.integral_4pi()
    total = np.zeros(hp.nside2npix(8))
    for k, s in enumerate(spins):
        u = north - s[2] * s
        u /= np.linalg.norm(u)
        v = np.cross(s, u)
        pt = np.cos(a) * s + np.sin(a) * (np.cos(w)[:, None] * u + np.sin(w)[:, None] * v)
        xt = s - (pt @ s)[:, None] * pt
        xt /= np.linalg.norm(xt, axis=1, keepdims=True)
        frames = beam_frames(xt, np.cross(pt, xt), pt, beam_frame_matrix(X_STAR, Y_STAR))
        tod = sum(
            straylight_tod_k(
                p.gain_dircos,
                norm,
                frames,
                views[b.name].direction[k],
                views[b.name].solid_angle_sr[k],
                b.temperature_k,
            )
            for b in default_bodies()
        )
        pix = hp.vec2pix(8, *frames[2].T)
        total += np.bincount(pix, weights=tod, minlength=total.size)
    np.testing.assert_allclose(maps.sums_k["total"], total, rtol=1e-10, atol=1e-18)
