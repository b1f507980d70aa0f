"""GRASP grid files: hand-written file, round trip, coordinate conventions, malformed input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.errors import BeamInferError
from beaminfer.formats.grasp import (
    GraspGrid,
    GraspGridError,
    GraspGridSet,
    grid_to_uv,
    read_grasp_grid,
    uv_to_grid,
    write_grasp_grid,
)

# A 3x3 uv grid in the documented layout: X (= u) varies fastest. Point (i, j) has
# F1 = (10 i + j) + 0.5 i_unit*j ... written out explicitly below.
HAND_FILE = """\
VERSION: TICRA-EM-FIELD-V0.1
Field data in grid
FREQUENCIES [GHz]:
  0.3000000000E+02
++++
1
1 3 2 1
0 0
-0.0100000000E+00 -0.0200000000E+00  0.0100000000E+00  0.0200000000E+00
3 3 0
 1.0E+00  0.0E+00  0.0E+00  0.0E+00
 2.0E+00  1.0E+00  0.0E+00  0.0E+00
 3.0E+00  0.0E+00  0.5E+00 -0.5E+00
 4.0E+00  0.0E+00  0.0E+00  0.0E+00
 5.0E+00  0.0E+00  0.0E+00  1.0E+00
 6.0E+00  0.0E+00  0.0E+00  0.0E+00
 7.0E+00  0.0E+00  0.0E+00  0.0E+00
 8.0E+00  0.0E+00  0.0E+00  0.0E+00
 0.9000000000+001  0.0E+00  0.0E+00  0.0E+00
"""


def _write(tmp_path, text, name="beam.grd"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_hand_written_3x3_file(tmp_path):
    g = read_grasp_grid(_write(tmp_path, HAND_FILE))
    assert g.header[0] == "VERSION: TICRA-EM-FIELD-V0.1"
    assert len(g.header) == 4
    assert (g.nset, g.icomp, g.ncomp, g.igrid, g.ktype) == (1, 3, 2, 1, 1)
    assert g.frequencies_ghz == (30.0,)
    s = g.sets[0]
    assert (s.nx, s.ny, s.klimit) == (3, 3, 0)
    np.testing.assert_allclose(s.x, [-0.01, 0.0, 0.01], atol=1e-15)
    np.testing.assert_allclose(s.y, [-0.02, 0.0, 0.02], atol=1e-15)
    # line k of the data is point (i, j) = (k % 3, k // 3): F1 real part is k + 1
    np.testing.assert_array_equal(s.field[:, :, 0].real.T.ravel(), np.arange(1.0, 10.0))
    assert s.field[1, 0, 0] == 2.0 + 1.0j
    assert s.field[2, 0, 1] == 0.5 - 0.5j
    assert s.field[1, 1, 1] == 1.0j
    assert s.field[2, 2, 0] == 9.0  # Fortran three-digit exponent without 'E'
    p = g.power()
    assert p[1, 0] == pytest.approx(5.0)
    assert p[2, 0] == pytest.approx(9.5)
    assert p[1, 1] == pytest.approx(26.0)
    np.testing.assert_allclose(g.power(component="second")[2, 0], 0.5)


def test_centre_offset_ix_iy(tmp_path):
    text = HAND_FILE.replace("\n0 0\n", "\n1 -2\n")
    s = read_grasp_grid(_write(tmp_path, text)).sets[0]
    # X = DX*IX + XS + DX*(i-1): DX = 0.01, DY = 0.02
    np.testing.assert_allclose(s.x, [0.0, 0.01, 0.02], atol=1e-15)
    np.testing.assert_allclose(s.y, [-0.06, -0.04, -0.02], atol=1e-15)


def _random_grid(rng, klimit_second=True):
    f1 = rng.normal(size=(5, 4, 2)) + 1j * rng.normal(size=(5, 4, 2))
    f1 *= 10.0 ** rng.uniform(-30, 5, size=f1.shape)
    s1 = GraspGridSet(0, 0, -1.5, -2.0, 1.5, 2.5, f1)
    f2 = rng.normal(size=(6, 3, 2)) + 1j * rng.normal(size=(6, 3, 2))
    limits = np.array([[2, 3], [1, 6], [4, 0]])
    for j, (i_s, i_n) in enumerate(limits):
        keep = np.zeros(6, bool)
        keep[i_s - 1 : i_s - 1 + i_n] = True
        f2[~keep, j, :] = 0.0
    s2 = GraspGridSet(2, -1, 0.1, 0.2, 0.6, 0.8, f2, limits if klimit_second else None)
    return GraspGrid(("line one", "  indented line two", ""), icomp=3, igrid=6, sets=(s1, s2))


def test_round_trip_identical(tmp_path):
    g = _random_grid(np.random.default_rng(1))
    path = write_grasp_grid(tmp_path / "rt.grd", g)
    h = read_grasp_grid(path)
    assert h.header == g.header
    assert (h.nset, h.icomp, h.ncomp, h.igrid) == (2, 3, 2, 6)
    for a, b in zip(g.sets, h.sets, strict=True):
        assert (a.ix, a.iy, a.nx, a.ny, a.klimit) == (b.ix, b.iy, b.nx, b.ny, b.klimit)
        for name in ("xs", "ys", "xe", "ye"):
            assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-10)
        np.testing.assert_allclose(b.field.real, a.field.real, rtol=1e-10, atol=0)
        np.testing.assert_allclose(b.field.imag, a.field.imag, rtol=1e-10, atol=0)
        np.testing.assert_allclose(b.x, a.x, rtol=1e-10)
        np.testing.assert_allclose(b.y, a.y, rtol=1e-10)
    np.testing.assert_array_equal(h.sets[1].row_limits, g.sets[1].row_limits)
    # writing what was read gives the same bytes
    again = write_grasp_grid(tmp_path / "rt2.grd", h)
    assert again.read_bytes() == path.read_bytes()


def test_three_components(tmp_path):
    rng = np.random.default_rng(2)
    f = rng.normal(size=(3, 2, 3)) + 1j * rng.normal(size=(3, 2, 3))
    g = GraspGrid(("near field",), 1, 1, (GraspGridSet(0, 0, 0.0, 0.0, 1.0, 1.0, f),))
    h = read_grasp_grid(write_grasp_grid(tmp_path / "nf.grd", g))
    assert h.ncomp == 3
    np.testing.assert_allclose(h.power(), np.sum(np.abs(f) ** 2, axis=-1), rtol=1e-10)


def _check_error(tmp_path, text, line, fragment):
    path = _write(tmp_path, text)
    with pytest.raises(GraspGridError) as info:
        read_grasp_grid(path)
    msg = str(info.value)
    assert isinstance(info.value, BeamInferError)
    assert str(path) in msg
    if line is not None:
        assert f"line {line}:" in msg, msg
    assert fragment in msg, msg


def test_malformed_files(tmp_path):
    lines = HAND_FILE.splitlines()
    # header never closed
    _check_error(tmp_path, HAND_FILE.replace("++++", "+++"), None, "'++++'")
    # unsupported KTYPE (line 6)
    _check_error(tmp_path, "\n".join(lines[:5] + ["2"] + lines[6:]), 6, "KTYPE")
    # wrong count of parameters on the NSET line (line 7)
    _check_error(tmp_path, "\n".join(lines[:6] + ["1 3 2"] + lines[7:]), 7, "expected 4 values")
    # non-numeric limits (line 9)
    bad = lines[:8] + ["-0.01 -0.02 abc 0.02"] + lines[9:]
    _check_error(tmp_path, "\n".join(bad), 9, "non-numeric")
    # non-numeric field value on the 4th data line (line 14)
    bad = lines[:13] + [" 4.0E+00  x.0E+00  0.0E+00  0.0E+00"] + lines[14:]
    _check_error(tmp_path, "\n".join(bad), 14, "non-numeric")
    # a data line with 3 values instead of 4 (line 12)
    bad = lines[:11] + [" 2.0E+00  1.0E+00  0.0E+00"] + lines[12:]
    _check_error(tmp_path, "\n".join(bad), 12, "expected 4 values")
    # truncated: last two rows missing
    _check_error(tmp_path, "\n".join(lines[:-2]) + "\n", 18, "file ends before")
    # surplus data: NY too small
    _check_error(tmp_path, HAND_FILE.replace("\n3 3 0\n", "\n3 2 0\n"), 17, "unexpected data")
    # KLIMIT out of range
    _check_error(tmp_path, HAND_FILE.replace("\n3 3 0\n", "\n3 3 2\n"), 10, "KLIMIT")
    # NaN field
    bad = lines[:10] + [" nan  0.0E+00  0.0E+00  0.0E+00"] + lines[11:]
    _check_error(tmp_path, "\n".join(bad), 11, "non-finite")
    # missing file
    with pytest.raises(GraspGridError, match="cannot read"):
        read_grasp_grid(tmp_path / "absent.grd")


def test_klimit_row_limits_out_of_range(tmp_path):
    text = """h\n++++\n1\n1 3 2 1\n0 0\n0 0 1 1\n2 1 1\n2 2\n1 0 0 0\n1 0 0 0\n"""
    _check_error(tmp_path, text, 8, "row limits")


def test_total_power_needs_orthogonal_components(tmp_path):
    g = GraspGrid(("x",), 5, 1, (GraspGridSet(0, 0, 0, 0, 1, 1, np.ones((2, 2, 2))),))
    with pytest.raises(GraspGridError, match="ICOMP = 5"):
        g.power()
    np.testing.assert_array_equal(g.power(component="first"), np.ones((2, 2)))


def test_coordinate_conventions():
    d = math.radians
    # elevation over azimuth: u = -sin Az cos El, v = sin El
    u, v = grid_to_uv(4, 10.0, 20.0)
    assert (u, v) == pytest.approx((-math.sin(d(10)) * math.cos(d(20)), math.sin(d(20))))
    # azimuth over elevation: u = -sin Az, v = cos Az sin El
    u, v = grid_to_uv(6, 10.0, 20.0)
    assert (u, v) == pytest.approx((-math.sin(d(10)), math.cos(d(10)) * math.sin(d(20))))
    # theta-phi: X = phi, Y = theta
    u, v = grid_to_uv(7, 90.0, 10.0)
    assert (u, v) == pytest.approx((0.0, math.sin(d(10))), abs=1e-15)
    # elevation and azimuth: the angle from the axis is hypot(Az, El)
    u, v = grid_to_uv(5, 3.0, 4.0)
    assert math.degrees(math.asin(math.hypot(u, v))) == pytest.approx(5.0)
    assert u < 0 < v
    rng = np.random.default_rng(3)
    az, el = rng.uniform(-8, 8, 50), rng.uniform(-8, 8, 50)
    for igrid in (1, 4, 5, 6):
        back = uv_to_grid(igrid, *grid_to_uv(igrid, az, el))
        np.testing.assert_allclose(back, (az, el), atol=1e-10)
    phi, theta = rng.uniform(0, 360, 50), rng.uniform(0, 10, 50)
    np.testing.assert_allclose(uv_to_grid(7, *grid_to_uv(7, phi, theta)), (phi, theta), atol=1e-9)
    with pytest.raises(GraspGridError, match="IGRID = 3"):
        grid_to_uv(3, 0.0, 0.0)
