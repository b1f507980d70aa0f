"""GRASP .cut reader/writer and the interpolated cut pattern."""

import numpy as np
import pytest

from beaminfer.errors import BeamInferError
from beaminfer.formats.grasp import CutFileError, GraspCut, read_cut_file, write_cut_file
from beaminfer.studies.straylight.grasp_cut import CutPattern, polar_cuts_from_gain
from beaminfer.studies.straylight.pattern import ParametricPattern

# Two polar cuts (phi = 0 and 90 deg), theta from -180 to 180 in 90 deg steps,
# E_theta and E_phi (ICOMP 1), far field (NCOMP 2). One number in Fortran style
# without the E ("0.5000000000+000"), as GRASP writes three-digit exponents.
HAND_FILE = """\
Field data in cuts, hand-written test pattern
 -0.1800000000E+03  0.9000000000E+02    5  0.0000000000E+00    1    1    2
  0.1000000000E+00  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00
  0.0000000000E+00  0.0000000000E+00  0.1000000000E+01  0.0000000000E+00
  0.2000000000E+01  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00
  0.1000000000E+01  0.1000000000E+01  0.5000000000+000 -0.5000000000E+00
  0.1000000000E+00  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00
Field data in cuts, hand-written test pattern
 -0.1800000000E+03  0.9000000000E+02    5  0.9000000000E+02    1    1    2
  0.1000000000E+00  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00
  0.3000000000E+00 -0.4000000000E+00  0.0000000000E+00  0.0000000000E+00
  0.2000000000E+01  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00
  0.1000000000E+01  0.0000000000E+00  0.0000000000E+00  0.1000000000E+01
  0.1000000000E+00  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00
"""
# power |E_theta|^2 + |E_phi|^2 at the grid nodes, by hand:
#   theta 0: 4; theta 180: 0.01; (90, 0): 2 + 0.5 = 2.5; (90, 180) (theta -90 of the
#   phi 0 cut): 1; (90, 90): 2; (90, 270) (theta -90 of the phi 90 cut): 0.25


@pytest.fixture
def hand_file(tmp_path):
    path = tmp_path / "hand.cut"
    path.write_text(HAND_FILE)
    return path


def test_hand_written_file_reads_correctly(hand_file):
    cuts = read_cut_file(hand_file)
    assert len(cuts) == 2
    c0, c1 = cuts
    assert (c0.v_ini_deg, c0.v_inc_deg, c0.v_num, c0.c_deg) == (-180.0, 90.0, 5, 0.0)
    assert (c1.c_deg, c1.icomp, c1.icut, c1.ncomp, c1.line) == (90.0, 1, 1, 2, 9)
    assert c0.text.startswith("Field data in cuts")
    np.testing.assert_array_equal(c0.positions_deg, [-180, -90, 0, 90, 180])
    assert c0.fields[3, 0] == 1 + 1j and c0.fields[3, 1] == 0.5 - 0.5j
    assert c1.fields[1, 0] == 0.3 - 0.4j and c1.fields[3, 1] == 1j
    np.testing.assert_allclose(c0.power(), [0.01, 1.0, 4.0, 2.5, 0.01])


def test_hand_written_pattern_values_and_integral(hand_file):
    p = CutPattern.from_file(hand_file)
    deg = np.deg2rad
    np.testing.assert_allclose(p.theta_rad, deg([0, 90, 180]))
    np.testing.assert_allclose(p.phi_rad, deg([0, 90, 180, 270]))
    nodes = p.gain(deg([90, 90, 90, 90, 0, 0, 180]), deg([0, 180, 90, 270, 0, 123, 77]))
    np.testing.assert_allclose(nodes, [2.5, 1.0, 2.0, 0.25, 4.0, 4.0, 0.01], rtol=1e-14)
    # bilinear in theta and periodic phi
    mid = p.gain(deg([45, 90, 90, 135]), deg([0, 45, 315, 180]))
    np.testing.assert_allclose(mid, [3.25, 2.25, 1.375, 0.505], rtol=1e-14)
    # exact integral of the interpolant, by hand: Q(theta) = sum_j (pi/2) P_j, then
    # int of the linear pieces times sin(theta): Q0 (1 - 2/pi) + Q1 4/pi + Q2 (1 - 2/pi)
    q0, q1, q2 = 8 * np.pi, (2.5 + 1.0 + 2.0 + 0.25) * np.pi / 2, 0.02 * np.pi
    expected = q0 * (1 - 2 / np.pi) + q1 * 4 / np.pi + q2 * (1 - 2 / np.pi)
    assert p.integral_4pi() == pytest.approx(expected, rel=1e-12)
    assert p.integral_4pi("healpix", nside_lo=128, nside_hi=512, cap_rad=0.1) == pytest.approx(
        expected, 1e-3
    )


def test_round_trip_of_the_parametric_pattern(tmp_path):
    ref = ParametricPattern()
    cuts = polar_cuts_from_gain(ref.gain, np.arange(0.0, 180.0, 15.0), 0.05, "parametric")
    path = write_cut_file(tmp_path / "param.cut", cuts)
    pat = CutPattern.from_file(path)
    assert pat.power.shape == (3601, 24)
    # nodes reproduce the pattern to the 11 digits written
    t, f = np.meshgrid(pat.theta_rad[::97], pat.phi_rad, indexing="ij")
    np.testing.assert_allclose(pat.gain(t, f), ref.gain(t, f), rtol=1e-9)
    exact, hpx = pat.integral_4pi(), pat.integral_4pi("healpix")
    assert abs(hpx / exact - 1) < 1e-3
    # linear interpolation of a beam sampled every sigma/4.7 overestimates its
    # integral by about (h/sigma)^2/12 = 0.4 %
    assert exact / ref.integral_4pi() - 1 == pytest.approx(0.0038, abs=0.001)
    assert pat.main_beam_fraction() == pytest.approx(ref.main_beam_fraction(), abs=2e-3)
    assert pat.source == str(path)


def _write(tmp_path, text, name="bad.cut"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            lambda s: s.replace("    5  0.0000000000E+00    1    1    2", "    5  0.0E+00  1  1"),
            r"line 2: expected 7 values for V_INI V_INC V_NUM C ICOMP ICUT NCOMP",
        ),
        (
            lambda s: s.replace(
                "  0.2000000000E+01  0.0000000000E+00  0.0000000000E+00  0.0000000000E+00\n",
                "  0.2E+01 0.0\n",
                1,
            ),
            r"line 5: expected 4 values",
        ),
        (
            lambda s: s.replace("0.1000000000E+01  0.1000000000E+01", "0.1000000000E+01  abc", 1),
            r"line 6: non-numeric row 4 of the cut at line 2: 'abc' is not a number",
        ),
        (
            lambda s: "\n".join(s.splitlines()[:12]) + "\n",
            r"line 13: file ends before row 4 of the cut at line 9",
        ),
        (
            lambda s: s.replace(
                "    5  0.0000000000E+00    1    1    2", "    5  0.0000000000E+00    1    7    2"
            ),
            r"line 2: ICUT=7",
        ),
        (
            lambda s: s.replace(
                "    5  0.0000000000E+00    1    1    2", "  5.5  0.0000000000E+00    1    1    2"
            ),
            r"line 2: V_NUM='5.5' must be an integer",
        ),
        (lambda s: "", r"no cuts found"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, edit, match):
    path = _write(tmp_path, edit(HAND_FILE))
    with pytest.raises(CutFileError, match=match) as err:
        CutPattern.from_file(path)
    assert str(path) in str(err.value)
    assert isinstance(err.value, BeamInferError)


def test_files_that_are_not_a_full_sphere_far_field(tmp_path, hand_file):
    ratio = _write(tmp_path, HAND_FILE.replace("    1    1    2\n", "    7    1    2\n"))
    with pytest.raises(CutFileError, match="ICOMP=7 holds cross-polar ratios"):
        CutPattern.from_file(ratio)
    near = _write(tmp_path, HAND_FILE.replace("    1    1    2\n", "    1    1    3\n"), "n.cut")
    with pytest.raises(CutFileError, match="line 3: expected 6 values"):
        read_cut_file(near)
    ones = np.ones((91, 2), dtype=complex)
    forward = [GraspCut("fwd", 0.0, 1.0, 91, c, 1, 1, 2, ones) for c in (0.0, 90.0)]
    with pytest.raises(CutFileError, match=r"cover theta 0\.\.90 deg only"):
        CutPattern.from_cuts(forward, source="fwd")
    odd = polar_cuts_from_gain(lambda t, f: np.ones_like(t), [45.0], 45.0)
    with pytest.raises(CutFileError, match=r"no sample at theta=45 deg, phi=0 deg"):
        CutPattern.from_cuts(read_cut_file(hand_file)[:1] + odd, source="mixed")
    near_field = [GraspCut("nf", -180.0, 90.0, 5, 0.0, 1, 1, 3, np.ones((5, 3), complex), 2)]
    with pytest.raises(CutFileError, match="near-field"):
        CutPattern.from_cuts(near_field)
    with pytest.raises(CutFileError, match="cannot read"):
        read_cut_file(tmp_path / "missing.cut")
