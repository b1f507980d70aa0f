"""The planet's disc seen from the spacecraft: IAU pole, sub-spacecraft latitude, area.

The simulator's projected area is checked against an independent computation: astropy's
own ephemeris for Saturn, the Earth-Moon barycentre and the Sun (ICRS), the spacecraft
1.5e6 km beyond the barycentre on the Sun line, light time by hand, and the IAU 2015 pole
formulas typed in here from Archinal et al. (2018), Table 2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr
from helpers import MODELS, simulate_one

# Archinal et al. (2018), Table 2: Saturn's north pole (deg, T in Julian centuries TDB)
SATURN_RA0, SATURN_RA_DOT, SATURN_DEC0, SATURN_DEC_DOT = 40.589, -0.036, 83.537, -0.004
SATURN_REQ_KM, SATURN_RPOL_KM = 60268.0, 54364.0
C_KM_S = 299792.458


@pytest.fixture(scope="module")
def saturn_tods(tmp_path_factory):
    out = tmp_path_factory.mktemp("saturn_disc")
    paths = simulate_one(
        MODELS / "paper_saturn1_elliptical.toml",
        out,
        targets={"planets": ["saturn"], "transits": [1, 2], "disc": "projected"},
    )
    return [xr.load_dataset(p) for p in paths]


def _independent_b_and_area(jd_tdb: float) -> tuple[float, float]:
    import astropy.units as u
    from astropy.coordinates import get_body_barycentric, solar_system_ephemeris
    from astropy.time import Time

    t = Time(jd_tdb, format="jd", scale="tdb")
    with solar_system_ephemeris.set("builtin"):
        sun = get_body_barycentric("sun", t).xyz.to_value(u.km)
        emb = get_body_barycentric("earth-moon-barycenter", t).xyz.to_value(u.km)
        away = (emb - sun) / np.linalg.norm(emb - sun)
        craft = emb + 1.5e6 * away
        sat = get_body_barycentric("saturn", t).xyz.to_value(u.km)
        for _ in range(3):
            lt_d = np.linalg.norm(sat - craft) / C_KM_S / 86400.0
            sat = get_body_barycentric("saturn", t - lt_d * u.day).xyz.to_value(u.km)
    g = (sat - craft) / np.linalg.norm(sat - craft)
    cent = (jd_tdb - 2451545.0) / 36525.0
    ra = math.radians(SATURN_RA0 + SATURN_RA_DOT * cent)
    dec = math.radians(SATURN_DEC0 + SATURN_DEC_DOT * cent)
    pole = np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
    b = math.asin(-float(pole @ g))
    r_pol_proj = math.sqrt((SATURN_REQ_KM * math.sin(b)) ** 2 + (SATURN_RPOL_KM * math.cos(b)) ** 2)
    return b, math.pi * SATURN_REQ_KM * r_pol_proj


def test_projected_area_matches_independent_geometry(saturn_tods):
    bs = []
    for ds in saturn_tods:
        a = ds.attrs
        b, area = _independent_b_and_area(float(a["sub_latitude_jd_tdb"]))
        assert a["disc"] == "projected"
        assert math.radians(a["sub_latitude_deg"]) == pytest.approx(b, abs=2e-4)
        assert a["disc_area_km2"] / area - 1 == pytest.approx(0.0, abs=1e-4)
        bs.append(b)
    # two transits at different B (2004-05-01 start: -23.9 and -21.8 deg)
    assert abs(math.degrees(bs[0] - bs[1])) > 1.0
    areas = [float(ds.attrs["disc_area_km2"]) for ds in saturn_tods]
    # the disc looks larger the more the pole tilts towards us: ~0.3 % between these two
    assert abs(areas[0] / areas[1] - 1) > 1e-3
    assert (areas[0] > areas[1]) == (abs(bs[0]) > abs(bs[1]))


def test_projected_area_limits():
    from beaminfer.instrument.planet_disc import disc_area_km2

    # B = 0: the oblate disc; B = 90 deg: the equatorial circle (the paper's pi R_eq^2)
    assert disc_area_km2("saturn", "projected", 0.0) == pytest.approx(
        math.pi * SATURN_REQ_KM * SATURN_RPOL_KM, rel=1e-14
    )
    assert disc_area_km2("saturn", "projected", math.pi / 2) == pytest.approx(
        math.pi * SATURN_REQ_KM**2, rel=1e-14
    )
    # issue 21: Saturn at B = 27 deg differs from pi R_eq R_pol by about 2 %
    ratio = disc_area_km2("saturn", "projected", math.radians(27.0)) / disc_area_km2(
        "saturn", "oblate"
    )
    assert 1.015 < ratio < 1.025
    with pytest.raises(ValueError, match="sub-spacecraft latitude"):
        disc_area_km2("saturn", "projected")


def test_jupiter_pole_periodic_terms():
    """Jupiter's pole at J2000.0: the constant terms plus the periodic ones at T = 0."""
    from beaminfer.geometry.planets import pole_radec_deg

    ra, dec = pole_radec_deg("jupiter", 2451545.0)
    s = [99.360714, 175.895369, 300.323162, 114.012305, 49.511251]
    a_ra = [0.000117, 0.000938, 0.001432, 0.000030, 0.002150]
    a_dec = [0.000050, 0.000404, 0.000617, -0.000013, 0.000926]
    exp_ra = 268.056595 + sum(a * math.sin(math.radians(t)) for a, t in zip(a_ra, s, strict=True))
    exp_dec = 64.495303 + sum(a * math.cos(math.radians(t)) for a, t in zip(a_dec, s, strict=True))
    assert float(ra) == pytest.approx(exp_ra, abs=1e-12)
    assert float(dec) == pytest.approx(exp_dec, abs=1e-12)


def test_budget_uses_the_recorded_projected_area(saturn_tods):
    """The budget reads B from the data and inverts with the simulator's projected area."""
    from beaminfer.products.budget import BeamDraws, tb_budget

    ds = saturn_tods[0]
    a = ds.attrs
    rng = np.random.default_rng(1)
    n = 4000
    sig = a["true_sigma_arcmin"] * np.exp(1e-4 * rng.standard_normal(n))
    rk = a["true_r_k_mk"] * np.exp(1e-4 * rng.standard_normal((n, 1)))
    from beaminfer.products.budget.draws import sphere_factor

    fac = sphere_factor(sig, a["true_x_star"], a["true_y_star"], a["true_r"], a["true_eps_deg"])
    draws = BeamDraws(
        sig,
        rk,
        ("Saturn I",),
        ("saturn",),
        (a["mean_distance_km"],),
        disc="projected",
        sphere_factor=fac,
        sub_latitude_deg=(a["sub_latitude_deg"],),
    )
    res = tb_budget([draws], sidelobe_fraction=0.0, presets=(), n_mc=1 << 12)["targets"][0]
    assert res["disc_area_km2"] == pytest.approx(a["disc_area_km2"], rel=1e-12)
    assert res["t_b_k"]["central"] == pytest.approx(a["t_b_k"], rel=2e-5)
    labels = [r["source"] for r in res["rows"]]
    assert "radius_pol" in labels
    # without B the budget falls back on the oblate disc and says so
    bare = BeamDraws(sig, rk, ("S",), ("saturn",), (a["mean_distance_km"],), disc="projected")
    out = tb_budget([bare], sidelobe_fraction=0.0, presets=(), n_mc=1 << 12)
    assert out["targets"][0]["disc"] == "oblate"
    assert any("sub-spacecraft latitude" in note for note in out["notes"])


def test_ring_areas_against_monte_carlo():
    """Hidden and emitting ring areas against uniform points on the sky plane."""
    from beaminfer.instrument.planet_disc import projected_polar_radius_km, saturn_ring_areas_km2

    b = math.radians(-20.0)
    s = abs(math.sin(b))
    rp = float(projected_polar_radius_km(SATURN_REQ_KM, SATURN_RPOL_KM, b))
    rng = np.random.default_rng(0)
    n, half = 2_000_000, 140_000.0
    x, y = rng.uniform(-half, half, (2, n))
    in_disc = (x / SATURN_REQ_KM) ** 2 + (y / rp) ** 2 <= 1.0
    r_ring = np.hypot(x, y / s)
    hidden = ring = 0.0
    for r1, r2, tau in ((91980.0, 117580.0, 1.5), (122170.0, 136775.0, 0.5)):
        eps = 1.0 - math.exp(-tau / s)
        on = (r_ring >= r1) & (r_ring <= r2)
        cell = (2 * half) ** 2 / n
        hidden += eps * np.count_nonzero(on & in_disc & (y < 0)) * cell  # near half
        ring += eps * np.count_nonzero(on & ~(in_disc & (y > 0))) * cell  # far half behind
    h, r = saturn_ring_areas_km2(b)
    assert h == pytest.approx(hidden, rel=0.01)
    assert r == pytest.approx(ring, rel=0.01)
    assert saturn_ring_areas_km2(0.0) == (0.0, 0.0)


@pytest.fixture(scope="module")
def saturn_rings_fit(tmp_path_factory):
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.products.budget import laplace_draws

    out = tmp_path_factory.mktemp("saturn_rings")
    (path,) = simulate_one(
        MODELS / "paper_saturn1_elliptical.toml",
        out,
        targets={"planets": ["saturn"], "transits": [1], "disc": "projected", "rings": True},
    )
    model = BeamModel("elliptical", load_transits([path]))
    return xr.load_dataset(path).attrs, laplace_draws(model, fit_map(model), n_draws=4000)


def test_rings_budget_recovers_the_disc_temperature(saturn_rings_fit):
    from beaminfer.products.budget import tb_budget

    attrs, draws = saturn_rings_fit
    assert attrs["rings"] and attrs["ring_hidden_km2"] > 0
    kw = {"presets": (), "n_mc": 1 << 14}
    with_rings = tb_budget([draws], **kw)["targets"][0]  # rings: as the data
    t_in = attrs["t_b_k"]
    lo, hi = with_rings["t_b_k"]["ci68"]
    assert lo <= t_in <= hi
    ring_row = next(r for r in with_rings["rows"] if r["source"] == "rings")
    assert ring_row["share"] > 0.1  # ring T_b error (Maris 2021 + 20 %): >10 % of the variance
    # ignoring the rings: T_eff = T_disc (A - H)/A + T_ring R/A, biased low here
    without = tb_budget([draws], rings=False, **kw)["targets"][0]
    a = attrs["disc_area_km2"]
    expect = (1 - attrs["ring_hidden_km2"] / a) + attrs["ring_t_b_k"] * attrs["ring_area_km2"] / (
        a * t_in
    )
    bias = without["t_b_k"]["central"] / with_rings["t_b_k"]["central"]
    assert expect < 0.97  # the hidden disc outweighs the rings' own emission at B = -20 deg
    assert bias == pytest.approx(expect, rel=1e-3)
    assert without["t_b_k"]["ci68"][1] < t_in
