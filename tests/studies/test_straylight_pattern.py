"""Parametric 4 pi pattern: levels, analytic integrals, two integration methods."""

import numpy as np
import pytest
from scipy.integrate import quad

from beaminfer.errors import BeamInferError
from beaminfer.studies.straylight.pattern import ParametricPattern, PatternError, SpilloverLobe

SIGMA = np.deg2rad(33.0 / 60.0) / np.sqrt(8 * np.log(2))


def _gauss_sphere_integral(sigma):
    """2 pi int_0^pi exp(-theta^2 / 2 sigma^2) sin(theta) dtheta, by scipy quad."""
    val, _ = quad(lambda t: np.exp(-0.5 * (t / sigma) ** 2) * np.sin(t), 0, 20 * sigma)
    return 2 * np.pi * val


def _floor_only(level_db):
    return ParametricPattern(
        near_level_db=None,
        lobes=(),
        forward_floor_db=level_db,
        back_floor_db=level_db,
        antispill_level_db=None,
    )


def test_levels_follow_the_parameters():
    p = ParametricPattern()
    deg = np.deg2rad
    # on axis: 1 plus the forward floor, slightly pulled down by the antispillover
    # weight exp((cos 90 deg - 1) / w^2) 90 deg away; half power at FWHM/2
    w = np.exp(-1.0 / deg(25.0) ** 2)
    level0 = -70.0 - 20.0 * 0.5 * (1 + np.tanh(-90.0 / 15.0))
    level = level0 + (-100.0 - level0) * w
    assert p.peak_gain() == pytest.approx(1.0 + 10 ** (level / 10), rel=1e-14)
    half = p.gain(deg(33.0 / 120.0), 0.3)
    assert 10 * np.log10(half) == pytest.approx(-3.0103, abs=0.01)
    # the antispillover centre is exactly its level (other terms are < 1e-30)
    assert 10 * np.log10(p.gain(deg(90.0), deg(180.0))) == pytest.approx(-100.0, abs=1e-9)
    # primary spillover lobe peak: its level plus the floor there (-80 dB)
    g = p.gain(deg(95.0), 0.0)
    step = 0.5 * (1 + np.tanh(5.0 / 15.0))  # the -70 -> -90 dB floor step, at 95 deg
    floor = 10 ** (-7.0 - 2.0 * step)
    lobe2 = 10**-7.5 * np.exp((np.cos(deg(30.0)) - 1) / deg(12.0) ** 2)
    assert g == pytest.approx(10**-6.5 + floor + lobe2, rel=1e-6)
    assert 10 * np.log10(g) == pytest.approx(-65.0, abs=0.2)
    # back hemisphere far from any feature: the back floor
    assert 10 * np.log10(p.gain(deg(179.9), deg(90.0))) == pytest.approx(-90.0, abs=0.1)


def test_floor_only_integral_is_analytic():
    level_db = -60.0
    p = _floor_only(level_db)
    expected = _gauss_sphere_integral(SIGMA) + 4 * np.pi * 10 ** (level_db / 10)
    assert p.integral_4pi("quadrature") == pytest.approx(expected, rel=1e-9)
    assert p.integral_4pi("healpix") == pytest.approx(expected, rel=2e-4)


def test_lobes_and_near_sidelobes_integrate_analytically():
    lobes = (SpilloverLobe(95.0, 0.0, -50.0, 8.0), SpilloverLobe(140.0, 250.0, -55.0, 20.0))
    p = ParametricPattern(
        near_level_db=-30.0,
        near_efold_deg=2.0,
        lobes=lobes,
        forward_floor_db=-90.0,
        back_floor_db=-90.0,
        antispill_level_db=None,
    )
    a, ef = 1e-3, np.deg2rad(2.0)

    def near(t):
        main = np.exp(-0.5 * (t / SIGMA) ** 2)
        return a * np.exp(-t / ef) * (1 - main) * np.sin(t)

    near_int = 2 * np.pi * quad(near, 0, np.pi, points=[5 * SIGMA, 10 * ef], limit=200)[0]
    fisher = sum(
        10 ** (lb.level_db / 10)
        * 2
        * np.pi
        * (1 - np.exp(-2 / np.deg2rad(lb.width_deg) ** 2))
        * np.deg2rad(lb.width_deg) ** 2
        for lb in lobes
    )
    expected = _gauss_sphere_integral(SIGMA) + near_int + fisher + 4 * np.pi * 1e-9
    assert p.integral_4pi() == pytest.approx(expected, rel=1e-7)


def test_default_pattern_two_methods_agree_to_0p1_percent():
    p = ParametricPattern()
    q = p.integral_4pi("quadrature")
    h = p.integral_4pi("healpix")
    assert abs(h / q - 1) < 1e-3
    # and the main beam holds most of the power, as a real 30 GHz beam (~98-99 %)
    f = p.main_beam_fraction()
    assert 0.97 < f < 0.995


def test_main_beam_fraction_of_a_pure_gaussian():
    p = _floor_only(-300.0)
    t_max = np.deg2rad(0.5)
    inside = 2 * np.pi * quad(lambda t: np.exp(-0.5 * (t / SIGMA) ** 2) * np.sin(t), 0, t_max)[0]
    assert p.main_beam_fraction(t_max) == pytest.approx(
        inside / _gauss_sphere_integral(SIGMA), 1e-9
    )


def test_scaled_raises_the_far_pattern_only():
    p = ParametricPattern()
    q = p.scaled(10.0)
    far = (np.deg2rad([90.0, 97.0, 150.0, 60.0]), np.deg2rad([180.0, 175.0, 30.0, 300.0]))
    assert np.allclose(q.gain(*far) / p.gain(*far), 10.0, rtol=1e-12)
    assert q.gain(0.0, 0.0) - 1 == pytest.approx(10 * (p.gain(0.0, 0.0) - 1), rel=1e-6)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"fwhm_arcmin": 0.0},
        {"near_efold_deg": -1.0},
        {"antispill_width_deg": 0.0},
        {"back_floor_db": float("nan")},
        {"lobes": (("not", "a", "lobe"),)},
    ],
)
def test_bad_parameters_are_rejected(kwargs):
    with pytest.raises(PatternError):
        ParametricPattern(**kwargs)


def test_bad_lobe_and_method():
    with pytest.raises(BeamInferError, match="width_deg"):
        SpilloverLobe(90.0, 0.0, -60.0, 0.0)
    with pytest.raises(PatternError, match="unknown integration method"):
        ParametricPattern().integral_4pi("simpson")
