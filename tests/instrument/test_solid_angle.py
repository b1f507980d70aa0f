"""The main-beam solid angle on the sphere: closed form vs numerical integration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN
from beaminfer.instrument.beams import GaussianBeam, gaussian_response
from beaminfer.instrument.solid_angle import (
    gaussian_sphere_factor,
    gaussian_sphere_solid_angle_sr,
    sphere_solid_angle_sr,
)


@pytest.mark.parametrize(
    "sigma_arcmin,r,eps_deg,x0,y0",
    [
        (14.0, 1.3, 0.0, DESIGN_X_STAR, DESIGN_Y_STAR),
        (14.0, 1.3, 37.0, DESIGN_X_STAR, DESIGN_Y_STAR),
        (30.0, 2.0, -60.0, 0.3, -0.2),
        (10.0, 1.0, 0.0, 0.0, 0.0),
    ],
)
def test_closed_form_matches_the_sphere_integral(sigma_arcmin, r, eps_deg, x0, y0):
    beam = GaussianBeam(sigma_arcmin, r, eps_deg, x0, y0)
    sp, sm, e = beam.sigma_plus_rad, beam.sigma_minus_rad, math.radians(eps_deg)
    sphere, plane = sphere_solid_angle_sr(
        lambda x, y: gaussian_response(x, y, x0, y0, sp, sm, e), x0, y0, 9 * sp, n=301
    )
    assert plane == pytest.approx(beam.omega_main_sr, rel=1e-10)
    # the closed form stops at O(sigma^2): the next term is 1e-7 of Omega at sigma_+ = 42'
    assert gaussian_sphere_solid_angle_sr(sp, sm, e, x0, y0) == pytest.approx(sphere, rel=3e-7)


def test_paper_centre_is_0p48_percent_larger_on_the_sphere():
    sp = sm = 14.0 * RAD_PER_ARCMIN
    factor = float(gaussian_sphere_factor(sp, sm, 0.0, DESIGN_X_STAR, DESIGN_Y_STAR))
    rho2 = DESIGN_X_STAR**2 + DESIGN_Y_STAR**2
    # leading term 1 / z* from the geometry alone
    assert factor == pytest.approx(1.0 / math.sqrt(1.0 - rho2), rel=2e-5)
    assert 100 * (factor - 1) == pytest.approx(0.48, abs=0.01)


def test_factor_broadcasts_over_draws():
    rng = np.random.default_rng(0)
    sp = rng.uniform(3e-3, 5e-3, 100)
    out = gaussian_sphere_factor(sp, sp / 1.3, rng.uniform(-1, 1, 100), 0.05, 0.07)
    assert out.shape == (100,) and np.all(out > 1)
