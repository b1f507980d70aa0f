"""Beam coefficients against analytic window functions and rotation symmetry."""

import healpy as hp
import numpy as np
import pytest

from beaminfer.beams.harmonics import (
    beam_frame_basis,
    blm_from_function,
    elliptical_gaussian,
    gaussian_blm,
)
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError

LMAX = 256


def _m_of(lmax, mmax):
    return hp.Alm.getlm(lmax, np.arange(hp.Alm.getsize(lmax, mmax)))[1]


def test_circular_gaussian_matches_the_gaussian_window():
    sigma = 60.0 * RAD_PER_ARCMIN
    blm = gaussian_blm(60.0, LMAX, 4)
    ell = np.arange(LMAX + 1)
    bl_analytic = np.exp(-0.5 * ell * (ell + 1) * sigma**2)
    bl = blm[: LMAX + 1].real / np.sqrt((2 * ell + 1) / (4 * np.pi))
    # exp(-l(l+1) sigma^2 / 2) is the small-beam window; corrections are O(sigma^2) ~ 3e-4.
    np.testing.assert_allclose(bl, bl_analytic, atol=1e-3)
    assert bl[0] == pytest.approx(1.0, abs=1e-14)
    assert np.max(np.abs(blm[LMAX + 1 :])) < 1e-12


def test_elliptical_symmetries_and_rotation():
    lmax, mmax = 128, 8
    m = _m_of(lmax, mmax)
    b0 = gaussian_blm(90.0, lmax, mmax, r=1.5, eps_deg=0.0)
    # eps = 0: mirror symmetric in y and point symmetric -> real, even m only.
    assert np.max(np.abs(b0.imag)) < 1e-12
    assert np.max(np.abs(b0[m % 2 == 1])) < 1e-12
    assert np.max(np.abs(b0[m == 2])) > 1e-3  # the ellipticity is really there
    # Rotating the pattern by eps about its axis multiplies b_lm by exp(-i m eps).
    eps = 35.0
    b1 = gaussian_blm(90.0, lmax, mmax, r=1.5, eps_deg=eps)
    np.testing.assert_allclose(b1, b0 * np.exp(-1j * m * np.deg2rad(eps)), atol=1e-11)


def test_function_interface_and_support_cut():
    lmax = 64
    # A top hat of radius 5 deg: b_00 normalised, b_l0 against the Legendre integral.
    cap = np.deg2rad(5.0)
    blm = blm_from_function(
        lambda t, p: (t < cap).astype(float), lmax, 0, theta_max_rad=cap, oversample=40
    )
    x = np.cos(cap)
    ell = np.arange(1, 6)
    # integral_x^1 P_l = (P_{l-1}(x) - P_{l+1}(x)) / (2l + 1); normalised by 2 pi (1 - x).
    from numpy.polynomial import legendre

    def p(n):
        return legendre.legval(x, np.eye(n + 1)[n])

    expect = [(p(n - 1) - p(n + 1)) / (1 - x) / (2 * n + 1) for n in ell]
    bl = blm[ell].real / np.sqrt((2 * ell + 1) / (4 * np.pi))
    np.testing.assert_allclose(bl, expect, rtol=2e-3)


def test_beam_frame_basis():
    b = beam_frame_basis(-5.76035e-2, 7.91971e-2)
    np.testing.assert_allclose(b @ b.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(b[2, :2], [-5.76035e-2, 7.91971e-2])
    assert np.linalg.det(b) == pytest.approx(1.0)
    np.testing.assert_allclose(beam_frame_basis(), np.eye(3))
    # x_B is x_T projected perpendicular to z_B: in the plane of x_T and z_B, towards x_T.
    assert abs(np.dot(b[0], np.cross(b[2], [1.0, 0.0, 0.0]))) < 1e-15
    assert b[0, 0] > 0.99


def test_bad_beams():
    with pytest.raises(BeamInferError, match="r = sigma"):
        elliptical_gaussian(10.0, 0.9, 0.0)
    with pytest.raises(BeamInferError, match="sigma_arcmin"):
        elliptical_gaussian(-1.0, 1.2, 0.0)
    with pytest.raises(BeamInferError, match="mmax"):
        gaussian_blm(30.0, 10, 11)
    with pytest.raises(BeamInferError, match="nphi"):
        gaussian_blm(30.0, 100, 10, nphi=8)
    with pytest.raises(BeamInferError, match="not a direction"):
        beam_frame_basis(0.9, 0.9)
    with pytest.raises(BeamInferError, match="finite values"):
        blm_from_function(lambda t, p: np.full_like(t, np.nan), 10, 2, theta_max_rad=1.0)
