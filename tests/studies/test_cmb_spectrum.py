"""The shipped sCDM spectrum and the user-file loader."""

import numpy as np
import pytest

from beaminfer.errors import BeamInferError
from beaminfer.studies.cmb.spectrum import SpectrumError, dl_from_cl, load_cl, sky_rms_uk


def test_shipped_table_is_cobe_normalised_scdm():
    cl = load_cl()
    assert cl.size >= 2001 and cl[0] == 0.0 and cl[1] == 0.0
    assert np.all(cl[2:] > 0.0)
    dl = dl_from_cl(cl)
    ell = np.arange(2, 21)
    # The documented normalisation: (2l+1)-weighted mean D_l over 2..20 = 12/5 Q^2, Q = 18 uK.
    mean = np.sum((2 * ell + 1) * dl[ell]) / np.sum(2 * ell + 1)
    assert mean == pytest.approx(12.0 / 5.0 * 18.0**2, rel=1e-6)
    # Sachs-Wolfe plateau within 20 % of the flat n=1 value at l = 10 (a near-flat sCDM tail).
    assert np.sqrt(dl[10]) == pytest.approx(np.sqrt(12.0 / 5.0) * 18.0, rel=0.2)
    # A flat, Omega_m = 1 universe: first acoustic peak near l = 220 (sound horizon geometry).
    assert 190 <= int(np.argmax(dl[:600])) <= 250
    # Damping tail: D_l at l = 2000 well below the first peak.
    assert dl[2000] < 0.1 * dl[:600].max()


def test_sky_rms_sum_matches_direct_formula():
    cl = np.zeros(5)
    cl[2:] = [4 * np.pi / 5, 0.0, 4 * np.pi / 9]  # (2l+1)/4pi C_l = 1 for l = 2, 4
    assert sky_rms_uk(cl) == pytest.approx(np.sqrt(2.0))


def _write(tmp_path, text, name="cl.txt"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_camb_style_dl_file_from_l2(tmp_path):
    ell = np.arange(2, 40)
    cl_true = 1e-10 / (ell * (ell + 1.0))  # K^2
    dl = ell * (ell + 1) * cl_true / (2 * np.pi)
    rows = "\n".join(f"{lv} {d:.12e} 0.0" for lv, d in zip(ell, dl, strict=True))
    p = _write(tmp_path, "# L TT EE\n" + rows + "\n")
    cl = load_cl(p, kind="dl", unit="K")
    assert cl.size == 40 and cl[0] == cl[1] == 0.0
    np.testing.assert_allclose(cl[2:], cl_true * 1e12, rtol=1e-10)


@pytest.mark.parametrize(
    "text, match",
    [
        ("0 1\n1 1\nfoo bar\n", "not a numeric table"),
        ("0 1\n1 1\n3 1\n4 1\n", "increase by one"),
        ("0 1\n1 -1\n2 1\n", "negative"),
        ("0 1\n1 nan\n2 1\n", "NaN"),
        ("5 1\n6 1\n7 1\n", "starting at 0, 1 or 2"),
        ("0 1\n1 1\n", "need >= 3"),
    ],
)
def test_bad_files_raise_clear_errors(tmp_path, text, match):
    with pytest.raises(SpectrumError, match=match):
        load_cl(_write(tmp_path, text))


def test_missing_file_and_bad_options(tmp_path):
    assert issubclass(SpectrumError, BeamInferError)
    with pytest.raises(SpectrumError, match="not found"):
        load_cl(tmp_path / "nope.txt")
    p = _write(tmp_path, "0 1\n1 1\n2 1\n")
    with pytest.raises(SpectrumError, match="column 3"):
        load_cl(p, column=3)
    with pytest.raises(SpectrumError, match="kind"):
        load_cl(p, kind="tt")
    with pytest.raises(SpectrumError, match="unit"):
        load_cl(p, unit="Jy")
