"""The transit sampler's per-ring matrix products against per-sample vector formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.beams.scenario import scenario_beam
from beaminfer.config.scenario import load, with_overrides
from beaminfer.geometry.frames import (
    direction_cosines,
    pointing_jacobian,
    rotate_small,
    telescope_frame,
)
from beaminfer.simulate.mission import build_geometry
from beaminfer.simulate.transits import (
    find_transits,
    phase_step_rad,
    ring_mid_jd,
    sample_transit,
)


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"systematics": {"pointing_error": "uniform", "pointing_error_arcmin": 1.0}},
        {"systematics": {"smearing": True, "pointing_error": "uniform"}},
        {"scanning": {"sampling": "circle", "patch_half_width_deg": 1.0}},
    ],
    ids=["ring", "pointing-error", "smearing", "circle"],
)
def test_samples_match_per_sample_formulas(models_dir, overrides):
    sc = with_overrides(load(models_dir / "paper_jupiter1_elliptical.toml"), **overrides)
    geom = build_geometry(sc, planets=["jupiter"])
    h = math.radians(sc.scanning.patch_half_width_deg)
    ring_ids = find_transits(geom, "jupiter", sc.beam.x_star, h)[0]
    beam = scenario_beam(sc)
    smp = sample_transit(sc, geom, "jupiter", ring_ids, beam, np.random.default_rng(7))
    assert smp.jd.size > 0 and np.all(np.diff(smp.jd) > 0)  # time order

    pick = np.random.default_rng(0).choice(smp.jd.size, 300, replace=False)
    spin_d = geom.law.spin_period_s / 86400.0
    dphi = phase_step_rad(sc)
    y = sc.systematics
    n_sub = y.smearing_oversample if y.smearing else 1
    for k in pick:
        i = int(np.searchsorted(ring_ids, smp.ring[k]))
        s_, e1, e2 = (
            geom.rings.s[smp.ring[k]],
            geom.rings.e1[smp.ring[k]],
            geom.rings.e2[smp.ring[k]],
        )
        phase = smp.spin_phase_rad[k]
        frac = phase / (2 * math.pi)
        if sc.scanning.sampling == "circle":
            ends = geom.rings.jd_start[smp.ring[k]] + (smp.circle[k] + np.arange(2)) * spin_d
        else:
            ends = ring_mid_jd(geom, np.array([smp.ring[k]]))[0] + np.arange(2) * spin_d
        np.testing.assert_allclose(smp.jd[k], ends[0] + frac * spin_d, rtol=0, atol=1e-9)
        g2, d2 = geom.planet_direction("jupiter", ends)
        g = g2[0] + frac * (g2[1] - g2[0])
        g /= np.linalg.norm(g)
        x_t, y_t, _ = telescope_frame(s_, e1, e2, geom.alpha_rad, phase)
        x, yv = direction_cosines(g, x_t, y_t)
        np.testing.assert_allclose([smp.x_t[k], smp.y_t[k]], [x, yv], rtol=0, atol=1e-14)
        np.testing.assert_allclose(smp.distance_km[k], d2[0] + frac * (d2[1] - d2[0]), rtol=1e-14)
        np.testing.assert_allclose(
            smp.jac[:, k], pointing_jacobian(g, x_t, y_t, e1, e2), rtol=0, atol=1e-13
        )
        xa, ya, _ = telescope_frame(s_, e1, e2, geom.alpha_rad, phase + dphi / 2)
        xb, yb, _ = telescope_frame(s_, e1, e2, geom.alpha_rad, phase - dphi / 2)
        np.testing.assert_allclose(
            smp.smear[:, k], [g @ (xa - xb), g @ (ya - yb)], rtol=0, atol=1e-15
        )
        d1, dd2 = smp.pointing_offset_rad[i]
        omega = d1 * e2 - dd2 * e1
        resp = 0.0
        for f in (np.arange(n_sub) + 0.5) / n_sub - 0.5:
            xs, ys, _ = telescope_frame(s_, e1, e2, geom.alpha_rad, phase + f * dphi)
            xs, ys = rotate_small(xs, omega), rotate_small(ys, omega)
            resp += beam.response(*direction_cosines(g, xs, ys)) / n_sub
        np.testing.assert_allclose(smp.response[k], resp, rtol=1e-10, atol=1e-15)
