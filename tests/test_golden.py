"""Every scenario in models/ simulates, fits and samples to the recorded values, with
stated tolerances (``tests/golden/digest.py``: TOLERANCES): the simulator's arrays to
1e-10 of their scale, MAP values to 1e-3 of their errors, posterior summaries within
five combined Monte Carlo standard errors. Bitwise digests depend on the CPU and the
library builds; they appear in a failure's message as a hint only."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden"


def _digest_module():
    sys.path.insert(0, str(GOLDEN))
    try:
        import digest
    finally:
        sys.path.remove(str(GOLDEN))
    return digest


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads((GOLDEN / "values.json").read_text())


@pytest.mark.slow
def test_products_equal_the_recorded_ones(tmp_path, recorded):
    digest = _digest_module()
    got = json.loads(json.dumps(digest.digest(tmp_path), sort_keys=True))
    bad = digest.compare(got, recorded)
    assert not bad, "\n".join(bad[:20])


def test_the_recorded_values_hold_numbers_and_tolerances(recorded):
    """values.json records numbers (not only digests) and the tolerances applied."""
    assert recorded["tolerances"]["tod_rtol"] == 1e-10
    rec = recorded["tod"]["paper_jupiter1_elliptical/jupiter_1.nc"]["signal_mk"]
    assert rec["scale"] > 0 and len(rec["samples"]) >= 16
    post = recorded["posterior"]["paper_jupiter1_elliptical"]["sigma_arcmin"]
    assert post["mcse_mean"][0] > 0 and post["sd"][0] > 0


@pytest.mark.parametrize(
    ("section", "edit", "fails"),
    [
        ("tod", 1 + 1e-12, False),  # a last-bit difference: within 1e-10
        ("tod", 1 + 1e-8, True),
        ("fit", 1 + 1e-12, False),
        ("fit", 1 + 1e-3, True),
        ("posterior", 1 + 1e-6, False),
        ("posterior", 1.5, True),
    ],
)
def test_the_comparison_applies_its_tolerances(recorded, section, edit, fails):
    """The comparison passes differences inside the tolerances and fails larger ones,
    whatever the digests say."""
    digest = _digest_module()
    got = copy.deepcopy(recorded)
    if section == "tod":
        rec = got["tod"]["paper_elliptical/jupiter_1.nc"]["signal_mk"]
        i = max(rec["samples"], key=lambda k: abs(rec["samples"][k]))
        rec["samples"][i] *= edit
        rec["sha256"] = "0" * 20
    elif section == "fit":
        rec = got["fit"]["paper_elliptical/fit_elliptical.json"]["params"]["sigma_arcmin"]
        rec["value"] *= edit
    else:
        rec = got["posterior"]["paper_jupiter1_elliptical"]["sigma_arcmin"]
        rec["mean"] = [m * edit for m in rec["mean"]]
    bad = digest.compare(got, recorded)
    assert bool(bad) == fails, bad
    if fails and section == "tod":
        assert "bitwise digest differs too: a hint only" in bad[0]
