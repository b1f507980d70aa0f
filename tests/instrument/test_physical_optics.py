"""Physical-optics beams against Hankel transforms and perturbation theory of the aperture.

The references here never use the FFT: they integrate the tapered aperture in polar
coordinates with scipy (``J0`` for the unaberrated field, ``J1`` for the first-order
coma term) or use closed forms (Parseval's theorem, the Fourier shift theorem).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import j0, j1, roots_legendre

from beaminfer.constants import ARCMIN_PER_RAD, RAD_PER_ARCMIN
from beaminfer.errors import ScenarioError
from beaminfer.instrument.grid_beam import BeamError, fwhm_cut, gaussian_fit
from beaminfer.instrument.physical_optics import (
    PhysicalOptics,
    load_physical_optics,
    physical_optics_beam,
)

LAMBDA_M = 299792458.0 / 30e9
K = 2 * math.pi / LAMBDA_M
TAPER_DB = -30.0
ALPHA = -TAPER_DB / 20 * math.log(10)  # amplitude exp(-ALPHA rho^2) is 10**(TAPER_DB/20) at rho=1
DEFAULT_TOML = Path(__file__).resolve().parents[2] / "models" / "beams" / "realistic_30ghz.toml"


def e0(u, a):
    """Unaberrated far field of the tapered disc of radius a (Hankel transform)."""
    val = quad(lambda r: math.exp(-ALPHA * (r / a) ** 2) * j0(K * u * r) * r, 0, a, limit=200)[0]
    return 2 * math.pi * val


def coma_term(u, a):
    """First-order coma field T(u) (coma_x = c gives E = E0 + 2 pi c T along the u axis)."""

    def f(r):
        rho = r / a
        return math.exp(-ALPHA * rho**2) * (3 * rho**3 - 2 * rho) * j1(K * u * r) * r

    return 2 * math.pi * math.sqrt(8) * quad(f, 0, a, limit=200)[0]


def fwhm_reference(diameter_m):
    a = diameter_m / 2
    peak = e0(0.0, a) ** 2
    u_half = brentq(lambda u: e0(u, a) ** 2 - 0.5 * peak, 1e-6, 2 * LAMBDA_M / a, xtol=1e-14)
    return 2 * u_half


def circular(**kw):
    base = dict(aperture_major_m=1.5, edge_taper_db=TAPER_DB, grid_half_width_arcmin=150.0)
    base.update(kw)
    return PhysicalOptics(**base)


@pytest.fixture(scope="module")
def circ_beam():
    return physical_optics_beam(circular())


def test_circular_fwhm_matches_hankel_transform(circ_beam):
    ref = fwhm_reference(1.5)
    assert 30 < ref * ARCMIN_PER_RAD < 36
    for angle_deg in (0.0, 30.0, 45.0, 90.0, 135.0):
        got = fwhm_cut(circ_beam, math.radians(angle_deg))
        assert got == pytest.approx(ref, rel=5e-4), angle_deg  # the issue asks 2 %
    shape = gaussian_fit(circ_beam)
    assert shape.ellipticity < 1.0005
    pu, pv = circ_beam.peak_offset()
    assert abs(pu) < 1e-9 and abs(pv) < 1e-9


def test_circular_profile_matches_hankel_transform(circ_beam):
    a = 0.75
    peak = e0(0.0, a) ** 2
    for off_arcmin in (5.0, 17.0, 30.0, 41.5):
        u = off_arcmin * RAD_PER_ARCMIN
        want = e0(u, a) ** 2 / peak
        got = circ_beam.response(circ_beam.x_star + u, circ_beam.y_star)
        assert got == pytest.approx(want, rel=2e-3, abs=1e-6)


def test_solid_angle_integrals(circ_beam):
    a = 0.75
    # Parseval: the whole pattern's solid angle is lambda^2 int|A|^2 / |int A|^2
    int_a = math.pi * a * a * (1 - math.exp(-ALPHA)) / ALPHA
    int_a2 = math.pi * a * a * (1 - math.exp(-2 * ALPHA)) / (2 * ALPHA)
    omega_total = LAMBDA_M**2 * int_a2 / int_a**2
    assert circ_beam.meta["omega_total_sr"] == pytest.approx(omega_total, rel=5e-4)
    # the grid (+-150 arcmin) holds all but a negligible part of it
    assert circ_beam.omega_main_sr == pytest.approx(omega_total, rel=5e-4)
    # within 60 arcmin of the axis: Hankel-transform pattern integrated with quad
    r_max = 60.0 * RAD_PER_ARCMIN
    peak = e0(0.0, a) ** 2
    omega_r = 2 * math.pi * quad(lambda u: e0(u, a) ** 2 / peak * u, 0, r_max, limit=200)[0]
    r2 = circ_beam.u_rad[:, None] ** 2 + circ_beam.v_rad[None, :] ** 2
    grid_r = circ_beam.power[r2 <= r_max**2].sum() * circ_beam.du_rad * circ_beam.dv_rad
    assert grid_r == pytest.approx(omega_r, rel=2e-4)
    # Gauss-Legendre integral of the interpolated beam over the grid = the grid's sum
    x, w = roots_legendre(400)
    half = circ_beam.u_rad[-1]
    uu, vv = np.meshgrid(half * x, half * x, indexing="ij")
    quad2 = np.sum(np.outer(w, w) * circ_beam.response_offset(uu, vv)) * half * half
    assert quad2 == pytest.approx(circ_beam.omega_main_sr, rel=2e-5)


def test_solid_angle_converges_with_grid_step():
    coarse = physical_optics_beam(circular(grid_half_width_arcmin=100.0, grid_step_arcmin=1.0))
    fine = physical_optics_beam(circular(grid_half_width_arcmin=100.0, grid_step_arcmin=0.5))
    assert fine.omega_main_sr == pytest.approx(coarse.omega_main_sr, rel=1e-4)
    assert fwhm_cut(fine, 0.0) == pytest.approx(fwhm_cut(coarse, 0.0), rel=1e-4)


def test_elliptical_aperture_scales_the_beam():
    po = PhysicalOptics(
        aperture_major_m=1.8,
        aperture_minor_m=1.3,
        aperture_angle_deg=112.0,
        edge_taper_db=TAPER_DB,
    )
    beam = physical_optics_beam(po)
    # anamorphic scaling: each principal cut is the circular beam of that diameter
    major = math.radians(22.0)  # the beam is widest across the aperture's major axis
    assert fwhm_cut(beam, major) == pytest.approx(fwhm_reference(1.3), rel=1e-3)
    assert fwhm_cut(beam, major + math.pi / 2) == pytest.approx(fwhm_reference(1.8), rel=1e-3)
    shape = gaussian_fit(beam)
    assert math.degrees(shape.angle_rad) == pytest.approx(22.0, abs=0.05)
    assert shape.ellipticity == pytest.approx(1.8 / 1.3, rel=0.01)


def test_tilt_and_beam_offset_shift_the_beam():
    c = 0.1  # waves rms of Noll tilt 2 rho cos(theta): phase 4 pi c X / a -> u = 2 c lambda / a
    beam = physical_optics_beam(circular(zernike_waves={"tilt_x": c, "tilt_y": -c / 2}))
    pu, pv = beam.peak_offset()
    assert pu == pytest.approx(2 * c * LAMBDA_M / 0.75, rel=1e-4)
    assert pv == pytest.approx(-c * LAMBDA_M / 0.75, rel=1e-4)
    beam = physical_optics_beam(circular(beam_offset_arcmin=(3.0, -2.0)))
    pu, pv = beam.peak_offset()
    assert pu * ARCMIN_PER_RAD == pytest.approx(3.0, rel=1e-4)
    assert pv * ARCMIN_PER_RAD == pytest.approx(-2.0, rel=1e-4)


@pytest.mark.parametrize("axis", ["coma_x", "coma_y"])
def test_coma_shifts_peak_and_raises_one_side(axis):
    """First-order perturbation theory: P(u) - P(-u) = 8 pi c E0(u) T(u) / E0(0)^2."""
    c, a = 0.01, 0.75
    beam = physical_optics_beam(circular(zernike_waves={axis: c}))
    e00 = e0(0.0, a)
    # peak shift -2 pi c T'(0) / E0''(0), derivatives from the small-u limits of J1, J0
    t_prime = (
        2
        * math.pi
        * math.sqrt(8)
        * quad(
            lambda r: (
                math.exp(-ALPHA * (r / a) ** 2) * (3 * (r / a) ** 3 - 2 * r / a) * (K * r / 2) * r
            ),
            0,
            a,
        )[0]
    )
    e0_second = (
        2
        * math.pi
        * quad(lambda r: math.exp(-ALPHA * (r / a) ** 2) * (-(K**2) * r**2 / 2) * r, 0, a)[0]
    )
    shift = -2 * math.pi * c * t_prime / e0_second
    assert shift < 0  # positive coma puts the peak at negative offsets
    pu, pv = beam.peak_offset()
    along, across = (pu, pv) if axis == "coma_x" else (pv, pu)
    assert along == pytest.approx(shift, rel=0.01)
    assert abs(across) < 1e-3 * abs(shift)
    for off_arcmin in (10.0, 20.0, 30.0, 40.0):
        s = off_arcmin * RAD_PER_ARCMIN
        want = 8 * math.pi * c * e0(s, a) * coma_term(s, a) / e00**2
        pts = [(s, 0.0), (-s, 0.0)] if axis == "coma_x" else [(0.0, s), (0.0, -s)]
        plus, minus = (float(beam.response_offset(*p)) for p in pts)
        assert want < 0  # the shoulder is on the side the peak moved to
        assert plus - minus == pytest.approx(want, rel=0.02, abs=2e-5)


def test_default_realistic_beam_file():
    po = load_physical_optics(DEFAULT_TOML)
    assert (po.x_star, po.y_star) == (-5.76035e-2, 7.91971e-2)
    beam = physical_optics_beam(po)
    shape = gaussian_fit(beam, level_db=-20.0)
    assert 30.0 <= shape.fwhm_rad * ARCMIN_PER_RAD <= 33.5
    assert 1.3 <= shape.ellipticity <= 1.4
    assert 15.0 <= math.degrees(shape.angle_rad) <= 25.0
    # coma: peak and shoulder towards the optical axis, n = -(x*, y*) / |(x*, y*)|
    n = -np.array([po.x_star, po.y_star]) / math.hypot(po.x_star, po.y_star)
    peak = np.array(beam.peak_offset())
    assert peak @ n > 1.0 * RAD_PER_ARCMIN
    step = shape.fwhm_rad
    towards = float(beam.response_offset(*(peak + step * n)))
    away = float(beam.response_offset(*(peak - step * n)))
    assert 10 * math.log10(towards / away) > 3.0
    assert beam.main_beam_fraction(level_db=-20.0) > 0.95


def test_invalid_parameters(tmp_path):
    with pytest.raises(BeamError, match="frequency_ghz"):
        PhysicalOptics(frequency_ghz=-30.0)
    with pytest.raises(BeamError, match="edge_taper_db"):
        PhysicalOptics(edge_taper_db=3.0)
    with pytest.raises(BeamError, match="exceeds"):
        PhysicalOptics(aperture_major_m=1.0, aperture_minor_m=1.2)
    with pytest.raises(BeamError, match="unknown Zernike term 'comma_x'"):
        PhysicalOptics(zernike_waves={"comma_x": 0.1})
    with pytest.raises(ScenarioError, match="unknown key"):
        PhysicalOptics.from_mapping({"diameter_m": 1.5})
    p = tmp_path / "b.toml"
    p.write_text("[physical_optics]\nedge_taper_db = 'steep'\n")
    with pytest.raises(ScenarioError, match="edge_taper_db"):
        load_physical_optics(p)
    p.write_text("[optics]\n")
    with pytest.raises(ScenarioError, match=r"missing table \[physical_optics\]"):
        load_physical_optics(p)
    p.write_text("[physical_optics\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_physical_optics(p)
