"""Every scenario in models/ simulates, fits and samples to the numbers recorded before
the one-way-house restructure (issue 13): TOD arrays and posterior draws bitwise, MAP
values to the last digit. ``tests/golden/digest.py`` documents how they are made."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "golden"


@pytest.mark.slow
def test_products_equal_the_recorded_ones(tmp_path):
    sys.path.insert(0, str(GOLDEN))
    try:
        from digest import digest
    finally:
        sys.path.remove(str(GOLDEN))
    expected = json.loads((GOLDEN / "values.json").read_text())
    got = json.loads(json.dumps(digest(tmp_path), sort_keys=True))
    for section in ("tod", "fit", "posterior"):
        assert sorted(got[section]) == sorted(expected[section]), section
        for key in expected[section]:
            assert got[section][key] == expected[section][key], f"{section}: {key}"
