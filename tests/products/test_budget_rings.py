"""Saturn's ring brightness per band: Planck-LFI's values (Maris et al. 2021), inflated.

The ring model of the simulator and the budget is ``constants.SATURN_RING_TB_K``. The
expected numbers below are typed from the Maris et al. 2021 abstract (9.2 +- 1.4,
12.6 +- 2.3, 16.2 +- 0.8 K at 30, 44, 70 GHz) and the stated 20 % model term, not read
back from the constants they check.
"""

from __future__ import annotations

import math

import pytest
import xarray as xr
from helpers import MODELS, simulate_one

from beaminfer.config.scenario import load, loads
from beaminfer.constants import SATURN_RING_TB_K
from beaminfer.errors import BeamInferError, ScenarioError

PLANCK_LFI_RINGS = {30.0: (9.2, 1.4), 44.0: (12.6, 2.3), 70.0: (16.2, 0.8)}


def test_ring_model_is_planck_lfi_per_band_with_a_20_percent_model_term():
    assert set(SATURN_RING_TB_K) == set(PLANCK_LFI_RINGS)
    for f, (t_k, err_k) in PLANCK_LFI_RINGS.items():
        mu, sd = SATURN_RING_TB_K[f]
        assert mu == t_k
        assert sd == pytest.approx(math.sqrt(err_k**2 + (0.2 * t_k) ** 2), rel=1e-12)
        assert sd > err_k  # a measurement error inflated, never shrunk
    # the figures docs/planets.md quotes
    assert [round(SATURN_RING_TB_K[f][1], 2) for f in (30.0, 44.0, 70.0)] == [2.31, 3.41, 3.34]


def test_ring_frequency_is_validated_in_the_scenario_and_the_budget():
    from beaminfer.products.budget import tb_budget

    text = load(MODELS / "planck2015_saturn_30ghz.toml").text
    assert "ring_frequency_ghz" not in text
    with_70 = text.replace("rings = true", "rings = true\nring_frequency_ghz = 70")
    assert with_70 != text
    assert loads(with_70, "<s70>").targets.ring_frequency_ghz == 70
    bad = text.replace("rings = true", "rings = true\nring_frequency_ghz = 45.0")
    with pytest.raises(ScenarioError, match=r"targets\.ring_frequency_ghz must be one of"):
        loads(bad, "<s45>")
    with pytest.raises(BeamInferError, match="ring_frequency_ghz must be one of"):
        tb_budget([], ring_frequency_ghz=45.0)


@pytest.fixture(scope="module")
def saturn_70ghz_rings(tmp_path_factory):
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.products.budget import laplace_draws

    out = tmp_path_factory.mktemp("saturn_70")
    (path,) = simulate_one(
        MODELS / "paper_saturn1_elliptical.toml",
        out,
        targets={
            "planets": ["saturn"],
            "transits": [1],
            "disc": "projected",
            "rings": True,
            "ring_frequency_ghz": 70.0,
        },
    )
    model = BeamModel("elliptical", load_transits([path]))
    return xr.load_dataset(path).attrs, laplace_draws(model, fit_map(model), n_draws=4000)


def test_a_70ghz_ringed_transit_is_budgeted_with_the_70ghz_rings(saturn_70ghz_rings):
    from beaminfer.products.budget import tb_budget

    attrs, draws = saturn_70ghz_rings
    assert attrs["ring_t_b_k"] == 16.2 and attrs["ring_frequency_ghz"] == 70.0
    kw = {"presets": (), "n_mc": 1 << 14}
    at_70 = tb_budget([draws], ring_frequency_ghz=70.0, **kw)
    lo, hi = at_70["targets"][0]["t_b_k"]["ci68"]
    assert lo <= attrs["t_b_k"] <= hi
    assert not any("simulated with T_ring" in n for n in at_70["notes"])
    # the 30 GHz ring model on 70 GHz data: a note, and T_disc = (T_eff - T_ring R/A) /
    # (1 - H/A) moves up by (16.2 - 9.2) R / (A - H)
    at_30 = tb_budget([draws], ring_frequency_ghz=30.0, **kw)
    assert any("simulated with T_ring = 16.2 K" in n for n in at_30["notes"])
    a, h, r = attrs["disc_area_km2"], attrs["ring_hidden_km2"], attrs["ring_area_km2"]
    shift = at_30["targets"][0]["t_b_k"]["central"] - at_70["targets"][0]["t_b_k"]["central"]
    assert shift == pytest.approx((16.2 - 9.2) * r / (a - h), rel=1e-6)
    # the ring row's sd: 3.34 K of T_ring times R/(A-H), relative to T_disc
    row = next(x for x in at_70["targets"][0]["rows"] if x["source"] == "rings")
    want_pct = 100 * 3.3373 * r / (a - h) / attrs["t_b_k"]
    assert row["sigma_pct"] == pytest.approx(want_pct, rel=0.05)
