"""Harmonic-space total convolution (ducc0) against real-space sums and healpy smoothing."""

import healpy as hp
import numpy as np
import pytest

from beaminfer.beams.harmonics import blm_from_offsets, elliptical_gaussian, gaussian_blm
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.studies.cmb.convolve import (
    beam_pointing,
    convolve_tod,
    pointing_angles,
    truncate_alm,
)
from beaminfer.studies.cmb.sky import realise_sky_alm
from beaminfer.studies.cmb.spectrum import load_cl

LMAX, MMAX, NSIDE = 256, 12, 512


@pytest.fixture(scope="module")
def sky():
    alm = realise_sky_alm(load_cl(), LMAX, seed=11)
    m = hp.alm2map(alm, NSIDE, lmax=LMAX)
    vec = np.array(hp.pix2vec(NSIDE, np.arange(hp.nside2npix(NSIDE)))).T
    return alm, m, vec


def _rot(theta, phi, psi):
    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    c, s = np.cos(theta), np.sin(theta)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return rz(phi) @ ry @ rz(psi)


def _ellgauss(dx, dy, sigma_rad, r, eps_rad):
    # Paper Eq. 1 written out independently of the package.
    sp, sm = sigma_rad * np.sqrt(r), sigma_rad / np.sqrt(r)
    a = np.cos(eps_rad) * dx + np.sin(eps_rad) * dy
    b = -np.sin(eps_rad) * dx + np.cos(eps_rad) * dy
    return np.exp(-0.5 * (a**2 / sp**2 + b**2 / sm**2))


def _direct(m, vec, axis, weight_fn, radius):
    pix = hp.query_disc(NSIDE, axis, radius)
    w = weight_fn(vec[pix])
    return np.sum(w * m[pix]) / np.sum(w)


def test_asymmetric_beam_equals_real_space_sum_at_two_orientations(sky):
    alm, m, vec = sky
    sig, r, eps = 60.0 * RAD_PER_ARCMIN, 1.6, np.deg2rad(10.0)
    blm = gaussian_blm(60.0, LMAX, MMAX, r=1.6, eps_deg=10.0)
    rms = np.std(m)
    pointings = [(0.7, 1.0), (1.9, 4.0), (2.6, 5.5)]
    th = np.array([p[0] for p in pointings])
    ph = np.array([p[1] for p in pointings])
    results = []
    for psi in (0.0, 1.2):
        harm = convolve_tod(alm, blm, LMAX, MMAX, th, ph, np.full(3, psi))
        direct = []
        for t, p in pointings:
            rot = _rot(t, p, psi)

            def w(v, rot=rot):
                vb = v @ rot  # beam-frame components R^T n of each sky direction
                return _ellgauss(vb[:, 0], vb[:, 1], sig, r, eps) * (vb[:, 2] > 0)

            direct.append(_direct(m, vec, rot[:, 2], w, 8 * sig * np.sqrt(r)))
        np.testing.assert_allclose(harm, direct, atol=0.01 * rms)
        results.append(harm)
    # The orientation matters by much more than the tolerance: psi is really tested.
    assert np.max(np.abs(results[0] - results[1])) > 0.05 * rms


def test_offaxis_beam_through_telescope_frames(sky):
    alm, m, vec = sky
    rng = np.random.default_rng(5)
    x0, y0 = -5.76035e-2, 7.91971e-2
    sig, r, eps = 50.0 * RAD_PER_ARCMIN, 1.4, np.deg2rad(25.0)
    n = 4
    z = rng.normal(size=(n, 3))
    z /= np.linalg.norm(z, axis=1)[:, None]
    x = rng.normal(size=(n, 3))
    x -= np.sum(x * z, axis=1)[:, None] * z
    x /= np.linalg.norm(x, axis=1)[:, None]
    y = np.cross(z, x)
    blm = blm_from_offsets(
        elliptical_gaussian(50.0, r, 25.0), LMAX, MMAX, x0=x0, y0=y0, theta_max_rad=0.2
    )
    th, ph, ps = beam_pointing(x, y, z, x0, y0)
    harm = convolve_tod(alm, blm, LMAX, MMAX, th, ph, ps)
    for i in range(n):
        # Directly: telescope direction cosines of every pixel, paper Eq. 1 about (x0, y0).
        def w(v, i=i):
            return _ellgauss(v @ x[i] - x0, v @ y[i] - y0, sig, r, eps) * (v @ z[i] > 0)

        centre = x0 * x[i] + y0 * y[i] + np.sqrt(1 - x0**2 - y0**2) * z[i]
        direct = _direct(m, vec, centre, w, 0.2)
        assert harm[i] == pytest.approx(direct, abs=0.01 * np.std(m))


def test_circular_beam_equals_healpy_smoothing(sky):
    alm, m, vec = sky
    sigma = 45.0 * RAD_PER_ARCMIN
    blm = gaussian_blm(45.0, LMAX, 2)
    rng = np.random.default_rng(2)
    th = np.arccos(rng.uniform(-1, 1, 200))
    ph = rng.uniform(0, 2 * np.pi, 200)
    harm = convolve_tod(alm, blm, LMAX, 2, th, ph, rng.uniform(0, 2 * np.pi, 200))
    smooth = hp.smoothing(m, sigma=sigma, lmax=LMAX)
    ref = hp.get_interp_val(smooth, th, ph)
    np.testing.assert_allclose(harm, ref, atol=0.01 * np.std(smooth))


def test_unit_monopole_gives_one_and_orientation_free_for_circular():
    lmax, mmax = 64, 4
    sky = np.zeros(hp.Alm.getsize(lmax), dtype=complex)
    sky[0] = np.sqrt(4 * np.pi)
    blm = gaussian_blm(120.0, lmax, mmax, r=1.5, eps_deg=30.0)
    out = convolve_tod(sky, blm, lmax, mmax, [0.3, 2.0], [0.1, 6.0], [0.0, 4.0])
    np.testing.assert_allclose(out, 1.0, rtol=1e-6)


def test_pointing_angles_convention():
    # At the equator, phi = 0: e_theta = -z, e_phi = +y.
    th, ph, ps = pointing_angles([[1.0, 0, 0]], [[0, 1.0, 0]])
    assert th[0] == pytest.approx(np.pi / 2) and ph[0] == pytest.approx(0.0)
    assert ps[0] == pytest.approx(np.pi / 2)
    th, ph, ps = pointing_angles([[1.0, 0, 0]], [[0, 0, -1.0]])
    assert ps[0] == pytest.approx(0.0)


def test_truncate_alm_matches_healpy():
    a = realise_sky_alm(np.ones(51), 50, seed=1)
    np.testing.assert_array_equal(truncate_alm(a, 50, 20, 5), hp.resize_alm(a, 50, 50, 20, 5))


def test_bad_input():
    sky = np.zeros(hp.Alm.getsize(16), dtype=complex)
    blm = gaussian_blm(300.0, 16, 2)
    with pytest.raises(BeamInferError, match="sky_alm has"):
        convolve_tod(sky[:-1], blm, 16, 2, [1.0], [1.0], [1.0])
    with pytest.raises(BeamInferError, match="beam_alm has"):
        convolve_tod(sky, blm, 16, 3, [1.0], [1.0], [1.0])
    with pytest.raises(BeamInferError, match="theta"):
        convolve_tod(sky, blm, 16, 2, [4.0], [1.0], [1.0])
    with pytest.raises(BeamInferError, match="same length"):
        convolve_tod(sky, blm, 16, 2, [1.0, 1.0], [1.0], [1.0])
    with pytest.raises(BeamInferError, match="unit vectors"):
        beam_pointing([[2.0, 0, 0]], [[0, 1.0, 0]], [[0, 0, 1.0]])
