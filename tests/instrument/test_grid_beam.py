"""GridBeam: tabulated elliptical Gaussians against Eq. 1 and its closed-form integrals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, FWHM_PER_SIGMA, RAD_PER_ARCMIN
from beaminfer.formats.grasp import GraspGrid, GraspGridSet, write_grasp_grid
from beaminfer.instrument.grid_beam import (
    BeamError,
    GridBeam,
    fwhm_cut,
    gaussian_fit,
    second_moments,
)

X_STAR, Y_STAR = DESIGN_X_STAR, DESIGN_Y_STAR
SP, SM, EPS = 16.0 * RAD_PER_ARCMIN, 12.0 * RAD_PER_ARCMIN, math.radians(25.0)


def eq1(u, v, sp=SP, sm=SM, eps=EPS):
    """Paper Eq. 1, written out independently of the package."""
    a = math.cos(eps) * u + math.sin(eps) * v
    b = -math.sin(eps) * u + math.cos(eps) * v
    return np.exp(-0.5 * (a**2 / sp**2 + b**2 / sm**2))


@pytest.fixture(scope="module")
def gauss_beam():
    return GridBeam.from_function(
        eq1, x_star=X_STAR, y_star=Y_STAR, half_width_rad=7 * SP, step_rad=0.1 * SM
    )


def test_solid_angle_is_2pi_sigma_plus_sigma_minus(gauss_beam):
    assert gauss_beam.omega_main_sr == pytest.approx(2 * math.pi * SP * SM, rel=1e-3)
    # the sphere's solid angle carries 1/w, w = cos(off-axis angle) at the beam centre
    w = math.sqrt(1 - X_STAR**2 - Y_STAR**2)
    assert gauss_beam.omega_sky_sr() / gauss_beam.omega_main_sr == pytest.approx(1 / w, rel=2e-5)


@pytest.mark.parametrize("method, step, tol", [("cubic", 0.1, 2e-4), ("linear", 0.06, 1e-3)])
def test_response_matches_eq1(method, step, tol):
    beam = GridBeam.from_function(
        eq1,
        x_star=X_STAR,
        y_star=Y_STAR,
        half_width_rad=7 * SP,
        step_rad=step * SM,
        method=method,
    )
    rng = np.random.default_rng(11)
    u = rng.uniform(-4 * SP, 4 * SP, 4000)
    v = rng.uniform(-4 * SP, 4 * SP, 4000)
    got = beam.response(X_STAR + u, Y_STAR + v)
    assert got.shape == u.shape
    assert np.max(np.abs(got - eq1(u, v))) < tol
    # broadcasting and zero outside the grid
    assert beam.response(np.array([[X_STAR]]), Y_STAR).shape == (1, 1)
    assert beam.response(X_STAR + 8 * SP, Y_STAR) == 0.0
    assert np.all(beam.response(X_STAR + u * 3, Y_STAR + v * 3) >= 0)


def test_elliptical_gaussian_constructor_matches_eq1():
    beam = GridBeam.elliptical_gaussian(SP, SM, EPS, x_star=X_STAR, y_star=Y_STAR)
    rng = np.random.default_rng(5)
    u, v = rng.uniform(-3 * SP, 3 * SP, (2, 2000))
    assert np.max(np.abs(beam.response(X_STAR + u, Y_STAR + v) - eq1(u, v))) < 2e-4
    assert beam.omega_main_sr == pytest.approx(2 * math.pi * SP * SM, rel=1e-4)


def test_peak_offset_subpixel():
    u0, v0 = 0.37 * 0.1 * SM, -2.61 * 0.1 * SM

    def shifted(u, v):
        return eq1(u - u0, v - v0)

    beam = GridBeam.from_function(
        shifted, x_star=0.0, y_star=0.0, half_width_rad=6 * SP, step_rad=0.1 * SM
    )
    pu, pv = beam.peak_offset()
    assert pu == pytest.approx(u0, abs=1e-6 * SM)
    assert pv == pytest.approx(v0, abs=1e-6 * SM)


def test_shape_measurements_recover_eq1(gauss_beam):
    # the fit is exact; the moments see the pixelised -20 dB contour (about 0.05 deg)
    for shape, angle_tol in ((gaussian_fit(gauss_beam), 1e-6), (second_moments(gauss_beam), 2e-3)):
        assert shape.sigma_major_rad == pytest.approx(SP, rel=2e-4)
        assert shape.sigma_minor_rad == pytest.approx(SM, rel=2e-4)
        assert shape.angle_rad == pytest.approx(EPS, abs=angle_tol)
        assert shape.ellipticity == pytest.approx(SP / SM, rel=3e-4)
        assert shape.fwhm_rad == pytest.approx(FWHM_PER_SIGMA * math.sqrt(SP * SM), rel=2e-4)
        assert abs(shape.u0_rad) < 1e-3 * SM and abs(shape.v0_rad) < 1e-3 * SM
    assert fwhm_cut(gauss_beam, EPS) == pytest.approx(2 * math.sqrt(2 * math.log(2)) * SP, rel=1e-5)
    assert fwhm_cut(gauss_beam, EPS + math.pi / 2) == pytest.approx(
        2 * math.sqrt(2 * math.log(2)) * SM, rel=1e-5
    )


def test_main_beam_fraction_circular_gaussian():
    s = 14.0 * RAD_PER_ARCMIN
    beam = GridBeam.from_function(
        lambda u, v: np.exp(-0.5 * (u * u + v * v) / s**2),
        x_star=X_STAR,
        y_star=Y_STAR,
        half_width_rad=8 * s,
        step_rad=0.04 * s,
    )
    r = 2.0 * s  # fraction of a 2-D Gaussian within r: 1 - exp(-r^2 / 2 s^2)
    assert beam.main_beam_fraction(radius_rad=r) == pytest.approx(1 - math.exp(-2.0), abs=2e-3)
    # the contour at level t encloses 1 - t of the power
    assert beam.main_beam_fraction(level_db=-10.0) == pytest.approx(0.9, abs=2e-3)
    with pytest.raises(BeamError, match="exactly one"):
        beam.main_beam_fraction()
    with pytest.raises(BeamError, match="grid edge"):
        beam.main_beam_fraction(level_db=-200.0)


def test_grasp_round_trip(tmp_path, gauss_beam):
    path = gauss_beam.to_grasp(tmp_path / "g.grd")
    back = GridBeam.from_grasp(path)
    assert back.x_star == X_STAR and back.y_star == Y_STAR
    np.testing.assert_allclose(back.u_rad, gauss_beam.u_rad, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(back.v_rad, gauss_beam.v_rad, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(back.power, gauss_beam.power, rtol=1e-9, atol=1e-300)
    assert back.omega_main_sr == pytest.approx(gauss_beam.omega_main_sr, rel=1e-9)
    other = GridBeam.from_grasp(path, x_star=0.01, y_star=-0.02)
    assert (other.x_star, other.y_star) == (0.01, -0.02)


def test_from_grasp_uv_power_from_all_components(tmp_path):
    # a uv grid (direction cosines) with equal co- and cross-polar power, decreasing u
    u = np.linspace(0.02, -0.02, 41)
    v = np.linspace(-0.02, 0.02, 41)
    p = eq1(u[:, None], v[None, :])
    f = np.stack([np.sqrt(p / 2), 1j * np.sqrt(p / 2)], axis=-1) * 7.0
    g = GraspGrid(("uv test",), 3, 1, (GraspGridSet(0, 0, u[0], v[0], u[-1], v[-1], f),))
    beam = GridBeam.from_grasp(
        write_grasp_grid(tmp_path / "uv.grd", g), x_star=X_STAR, y_star=Y_STAR
    )
    assert beam.meta["peak_power_file"] == pytest.approx(49.0, rel=1e-6)
    rng = np.random.default_rng(8)
    uu, vv = rng.uniform(-0.015, 0.015, (2, 500))
    assert np.max(np.abs(beam.response(X_STAR + uu, Y_STAR + vv) - eq1(uu, vv))) < 1e-3


@pytest.mark.parametrize("igrid", [4, 6])
def test_from_grasp_azimuth_elevation_grid(tmp_path, igrid):
    # an Az/El grid in degrees; the field is Eq. 1 evaluated at the GRASP direction cosines
    az = np.linspace(-1.6, 1.6, 81)
    el = np.linspace(-1.5, 1.5, 76)
    a, e = np.deg2rad(az)[:, None], np.deg2rad(el)[None, :]
    if igrid == 4:  # elevation over azimuth
        u, v = -np.sin(a) * np.cos(e), np.sin(e) + 0 * a
    else:  # azimuth over elevation
        u, v = -np.sin(a) + 0 * e, np.cos(a) * np.sin(e)
    f = np.stack([np.sqrt(eq1(u, v)), np.zeros_like(u)], axis=-1).astype(complex)
    g = GraspGrid(("azel",), 3, igrid, (GraspGridSet(0, 0, az[0], el[0], az[-1], el[-1], f),))
    beam = GridBeam.from_grasp(
        write_grasp_grid(tmp_path / "ae.grd", g), x_star=X_STAR, y_star=Y_STAR
    )
    assert beam.meta["resampled_from_igrid"] == igrid
    rng = np.random.default_rng(9)
    uu, vv = rng.uniform(-3 * SP, 3 * SP, (2, 1000))
    assert np.max(np.abs(beam.response(X_STAR + uu, Y_STAR + vv) - eq1(uu, vv))) < 1e-3
    assert beam.omega_main_sr == pytest.approx(2 * math.pi * SP * SM, rel=2e-3)


@pytest.mark.parametrize(
    "phi, theta",
    [
        (np.arange(0.0, 360.0, 5.0), np.linspace(0.0, 2.0, 201)),  # open periodic phi
        (np.arange(0.0, 180.0, 5.0), np.linspace(-2.0, 2.0, 401)),  # half phi, signed theta
    ],
)
def test_from_grasp_theta_phi_grid(tmp_path, phi, theta):
    t, ph = np.deg2rad(theta)[None, :], np.deg2rad(phi)[:, None]
    u, v = np.sin(t) * np.cos(ph), np.sin(t) * np.sin(ph)
    f = np.stack([np.sqrt(eq1(u, v)), np.zeros_like(u)], axis=-1).astype(complex)
    g = GraspGrid(("tp",), 3, 7, (GraspGridSet(0, 0, phi[0], theta[0], phi[-1], theta[-1], f),))
    beam = GridBeam.from_grasp(write_grasp_grid(tmp_path / "tp.grd", g), method="linear")
    rng = np.random.default_rng(10)
    uu, vv = rng.uniform(-2.5 * SP, 2.5 * SP, (2, 1000))
    # 5 deg phi steps: linear interpolation across phi limits the accuracy
    assert np.max(np.abs(beam.response(uu, vv) - eq1(uu, vv))) < 2e-2
    assert beam.omega_main_sr == pytest.approx(2 * math.pi * SP * SM, rel=5e-3)


def test_invalid_grid_beams():
    u = np.linspace(-1e-2, 1e-2, 11)
    p = np.ones((11, 11))
    with pytest.raises(BeamError, match="shape"):
        GridBeam(u, u[:-1], p)
    with pytest.raises(BeamError, match="uniformly"):
        GridBeam(np.r_[u[:-1], 0.05], u, p)
    with pytest.raises(BeamError, match="increasing"):
        GridBeam(u[::-1], u, p)
    with pytest.raises(BeamError, match="non-negative"):
        GridBeam(u, u, p - 2.0 * np.eye(11))
    with pytest.raises(BeamError, match="non-finite"):
        GridBeam(u, u, np.where(np.eye(11) > 0, np.nan, 1.0))
    with pytest.raises(BeamError, match="method"):
        GridBeam(u, u, p, method="nearest")
    with pytest.raises(BeamError, match="x_star"):
        GridBeam(u, u, p, x_star=1.5)
    beam = GridBeam(u, u, 3.0 * p)
    assert beam.power.max() == 1.0  # normalised to the peak
    with pytest.raises(ValueError):
        beam.power[0, 0] = 2.0  # read-only
