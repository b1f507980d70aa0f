"""The Sect. 3.3 study on the prototype scan circles."""

import numpy as np
import pytest

from beaminfer.errors import BeamInferError
from beaminfer.studies.cmb.scan import scan_circles
from beaminfer.studies.cmb.spectrum import load_cl
from beaminfer.studies.cmb.study import (
    default_beams,
    difference_pairs,
    expected_difference_rms_uk,
    gaussian_beam,
    run_study,
)


def test_scan_circles_geometry():
    s = scan_circles(alpha_deg=80.0, n_circles=3, spin_step_arcmin=2.5, sample_step_arcmin=5.0)
    assert s.n_samples == 3 * round(360 * 60 * np.sin(np.deg2rad(80.0)) / 5.0)
    for v in (s.x_t, s.y_t, s.z_t):
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(s.x_t * s.z_t, axis=1), 0.0, atol=1e-14)
    np.testing.assert_allclose(np.cross(s.z_t, s.x_t), s.y_t, atol=1e-14)
    # The spin axis of circle k is at longitude k * 2.5' in the ecliptic, 80 deg from p.
    for k in range(3):
        lon = np.deg2rad(k * 2.5 / 60)
        spin = np.array([np.cos(lon), np.sin(lon), 0.0])
        sel = s.circle == k
        np.testing.assert_allclose(s.z_t[sel] @ spin, np.cos(np.deg2rad(80.0)), atol=1e-14)
        # x_T lies in the plane of spin axis and boresight, on the spin-axis side.
        assert np.all(s.x_t[sel] @ spin > 0)
    step = np.degrees(np.arccos(np.sum(s.z_t[1:100] * s.z_t[:99], axis=1))) * 60
    np.testing.assert_allclose(step, 5.0, rtol=1e-3)
    with pytest.raises(BeamInferError, match="alpha_deg"):
        scan_circles(alpha_deg=0.0)


def test_pairs_follow_the_paper():
    assert difference_pairs(["realistic", "elliptical", "circular"]) == [
        ("elliptical", "circular"),
        ("circular", "realistic"),
        ("elliptical", "realistic"),
    ]
    assert difference_pairs(["circular", "elliptical"]) == [("elliptical", "circular")]


# slow (issue 27, ~8 s): lmax 1000 on three circles; the study's wiring stays fast through
# test_identical_beams_give_zero_difference and tests/cli/test_cmb_cli.py
@pytest.mark.slow
def test_study_rms_ordered_as_in_paper_and_near_ensemble_value():
    # lmax 1000 / mmax 6 changes the TODs by < 0.03 uK from lmax 2000 (docs/cmb_convolution.md).
    cl = load_cl()
    beams = default_beams()
    res = run_study(cl, scan_circles(), beams, lmax=1000, mmax=6, seed=1234)
    rms = res.rms_uk
    assert set(rms) == {"elliptical-circular", "circular-realistic", "elliptical-realistic"}
    # Paper ordering: elliptical-vs-realistic the smallest, by a factor ~3 below circular.
    assert rms["elliptical-realistic"] < rms["elliptical-circular"]
    assert 2.0 < rms["circular-realistic"] / rms["elliptical-realistic"] < 5.0
    # Ensemble prediction from the beam coefficients alone: one realisation on three
    # adjacent circles scatters about it by a few per cent (seeds 1, 2, 3: < 4 %).
    for key, (a, b) in {
        "elliptical-circular": ("elliptical", "circular"),
        "elliptical-realistic": ("elliptical", "realistic"),
    }.items():
        expect = expected_difference_rms_uk(cl, beams[a], beams[b], lmax=1000, mmax=6)
        assert rms[key] == pytest.approx(expect, rel=0.15)
    assert 30.0 < res.sky_rms_uk < 150.0


def test_identical_beams_give_zero_difference():
    cl = load_cl()
    s = scan_circles(n_circles=1, sample_step_arcmin=30.0)
    g = dict(sigma_arcmin=20.0, x0=-5.5e-2, y0=7.3e-2)
    beams = {"circular": gaussian_beam("circular", **g), "elliptical": gaussian_beam("x", **g)}
    res = run_study(cl, s, beams, lmax=400, mmax=4, seed=1)
    d = res.differences[("elliptical", "circular")]
    assert np.max(np.abs(d)) < 1e-5 * res.sky_rms_uk
