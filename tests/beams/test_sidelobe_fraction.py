"""f_sl = 1 - Omega_main / Omega_4pi from a beam model, against independent integrals.

Physical-optics beams: the FFT pattern's f_sl against the far field computed here by
direct quadrature of the aperture integral (a Hankel transform for a circular aperture;
Gauss-Legendre over an elliptical, comatic aperture), integrated over the main beam by
scipy quad / polar quadrature, with Omega_4pi from the continuous Parseval identity.
The straylight study's 4 pi pattern: against a HEALPix pixel sum written here.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate, optimize, special

from beaminfer.beams.sidelobe import (
    SidelobeError,
    beam_model_from_tod_attrs,
    grid_sidelobe_fraction,
    pattern_sidelobe_fraction,
    physical_optics_sidelobe_fraction,
    sidelobe_from_beam_model,
)
from beaminfer.constants import RAD_PER_ARCMIN, SPEED_OF_LIGHT_KM_S
from beaminfer.instrument.physical_optics import (
    PhysicalOptics,
    load_physical_optics,
    physical_optics_beam,
)
from beaminfer.studies.straylight.pattern import ParametricPattern

TOL = 1e-3  # absolute, on f_sl


def _alpha(edge_db: float) -> float:
    return -edge_db * math.log(10.0) / 20.0  # amplitude exp(-alpha rho^2), power edge_db at rim


def _hankel_f_sl(freq_ghz, diameter_m, edge_db, radius_arcmin) -> float:
    """f_sl of a circular Gaussian-tapered aperture by direct quadrature (no FFT)."""
    lam = SPEED_OF_LIGHT_KM_S * 1e3 / (freq_ghz * 1e9)
    a, al, k = 0.5 * diameter_m, _alpha(edge_db), 2 * math.pi / lam

    def field(rho):  # E(rho) / (2 pi), rho the direction-cosine offset
        return integrate.quad(
            lambda r: math.exp(-al * (r / a) ** 2) * special.j0(k * rho * r) * r, 0, a, limit=200
        )[0]

    e0 = field(0.0)
    rm = radius_arcmin * RAD_PER_ARCMIN
    nulls = [z / (k * a) for z in special.jn_zeros(0, 12) if z / (k * a) < rm]
    om_main = (
        2
        * math.pi
        * integrate.quad(lambda p: p * field(p) ** 2, 0, rm, points=nulls or None, limit=400)[0]
        / (e0 * e0)
    )
    i2 = integrate.quad(lambda r: math.exp(-2 * al * (r / a) ** 2) * r, 0, a)[0]
    om_total = lam**2 * 2 * math.pi * i2 / (2 * math.pi * e0) ** 2  # Parseval
    return 1.0 - om_main / om_total


@pytest.mark.parametrize(
    ("edge_db", "radius_arcmin"), [(-30.0, 82.0), (-30.0, 45.0), (-10.0, 60.0), (-10.0, 40.0)]
)
def test_circular_physical_optics_matches_hankel_quadrature(edge_db, radius_arcmin):
    po = PhysicalOptics(frequency_ghz=30.0, aperture_major_m=1.5, edge_taper_db=edge_db)
    got = physical_optics_sidelobe_fraction(po, radius_arcmin=radius_arcmin, errors={})
    ref = _hankel_f_sl(30.0, 1.5, edge_db, radius_arcmin)
    print(f"f_sl {got.f_sl:.6f} hankel {ref:.6f}")
    assert got.f_sl == pytest.approx(ref, abs=TOL)
    assert got.f_sl > 0 and f"{radius_arcmin:g}'" in got.boundary


def _zernike_coma(rho, theta, cx, cy):
    return math.sqrt(8.0) * (3 * rho**3 - 2 * rho) * (cx * np.cos(theta) + cy * np.sin(theta))


def test_comatic_elliptical_physical_optics_matches_direct_quadrature():
    """An elliptical, comatic, -12 dB aperture: far field by Gauss-Legendre quadrature of
    the aperture integral, its peak found by optimisation, the main beam (a 70' circle
    around the peak) by polar quadrature, Omega_4pi by Parseval on the continuous taper."""
    cx, cy = -0.06, 0.08
    po = PhysicalOptics(
        frequency_ghz=30.0,
        aperture_major_m=1.8,
        aperture_minor_m=1.3,
        aperture_angle_deg=112.0,
        edge_taper_db=-12.0,
        zernike_waves={"coma_x": cx, "coma_y": cy},
    )
    lam = po.wavelength_m
    k = 2 * math.pi / lam
    a, b, al = 0.9, 0.65, _alpha(-12.0)
    beta = math.radians(112.0)
    # aperture: unit disc (rho, theta) from x_T -> principal (p', q') -> metres
    xr, wr = np.polynomial.legendre.leggauss(48)
    rho = 0.5 * (xr + 1)
    wr = 0.5 * wr
    nt = 96
    th = 2 * math.pi * np.arange(nt) / nt
    rr, tt = np.meshgrid(rho, th, indexing="ij")
    xn, yn = rr * np.cos(tt), rr * np.sin(tt)
    p_, q_ = math.cos(beta) * xn + math.sin(beta) * yn, -math.sin(beta) * xn + math.cos(beta) * yn
    big_x = math.cos(beta) * a * p_ - math.sin(beta) * b * q_
    big_y = math.sin(beta) * a * p_ + math.cos(beta) * b * q_
    w = (wr[:, None] * rr * (2 * math.pi / nt)) * a * b
    amp = np.exp(-al * rr**2) * np.exp(2j * math.pi * _zernike_coma(rr, tt, cx, cy))
    aw, bx, by = (amp * w).ravel(), big_x.ravel(), big_y.ravel()

    def power(u, v):
        u, v = np.atleast_1d(u), np.atleast_1d(v)
        out = np.empty(u.size)
        for s in range(0, u.size, 2048):
            ph = np.exp(-1j * k * (np.outer(u[s : s + 2048], bx) + np.outer(v[s : s + 2048], by)))
            out[s : s + 2048] = np.abs(ph @ aw) ** 2
        return out

    pk = optimize.minimize(lambda q: -power(q[0] * 1e-3, q[1] * 1e-3)[0], [0.0, 0.0], tol=1e-12)
    u0, v0 = pk.x * 1e-3
    p0 = power(u0, v0)[0]
    rm = 70.0 * RAD_PER_ARCMIN
    xg, wg = np.polynomial.legendre.leggauss(12)
    edges = np.linspace(0, rm, 11)
    rad = (
        0.5 * (edges[1:, None] - edges[:-1, None]) * xg + 0.5 * (edges[1:, None] + edges[:-1, None])
    ).ravel()
    w_rad = (0.5 * (edges[1:, None] - edges[:-1, None]) * wg).ravel() * rad
    npsi = 72
    psi = 2 * math.pi * np.arange(npsi) / npsi
    uu = (u0 + rad[:, None] * np.cos(psi)).ravel()
    vv = (v0 + rad[:, None] * np.sin(psi)).ravel()
    om_main = (
        float((power(uu, vv).reshape(rad.size, npsi).sum(1) * w_rad).sum())
        * 2
        * math.pi
        / npsi
        / p0
    )
    taper2 = math.pi * a * b * (1 - math.exp(-2 * al)) / (2 * al)  # int |A|^2 dX dY
    om_total = lam**2 * taper2 / p0
    ref = 1.0 - om_main / om_total
    got = physical_optics_sidelobe_fraction(po, radius_arcmin=70.0)
    print(f"f_sl {got.f_sl:.6f} direct {ref:.6f}")
    assert got.f_sl == pytest.approx(ref, abs=TOL)
    assert ref > 0.005  # a -12 dB taper with coma leaves a measurable fraction outside
    # the beam model's error: each parameter's term, added in quadrature
    assert set(got.terms) == {"edge_taper_db", "coma_x", "coma_y"}
    assert got.f_sl_err == pytest.approx(math.sqrt(sum(t * t for t in got.terms.values())))
    assert got.f_sl_err > 0


def test_straylight_pattern_matches_healpix_sum():
    hp = pytest.importorskip("healpy")
    pat = ParametricPattern()
    got = pattern_sidelobe_fraction(pat)
    th_m = 2.5 * 33.0 * RAD_PER_ARCMIN
    inner = hp.query_disc(4096, (0.0, 0.0, 1.0), th_m)
    xi, yi, zi = hp.pix2vec(4096, inner)
    main = float(pat.gain_dircos(xi, yi, zi).sum()) * hp.nside2pixarea(4096)
    x, y, z = hp.pix2vec(512, np.arange(hp.nside2npix(512)))
    out = z < math.cos(th_m)
    rest = float(pat.gain_dircos(x[out], y[out], z[out]).sum()) * hp.nside2pixarea(512)
    print(f"f_sl {got.f_sl:.6f} healpix {rest / (main + rest):.6f}")
    assert got.f_sl == pytest.approx(rest / (main + rest), abs=TOL)
    assert got.f_sl > 0.005 and 0 < got.f_sl_err < got.f_sl
    # louder sidelobes, larger fraction: the level error's sign
    assert got.terms["level_db"] > 0


def test_boundary_and_inputs_are_checked():
    beam = physical_optics_beam(PhysicalOptics(grid_half_width_arcmin=60.0))
    with pytest.raises(SidelobeError, match="exceeds the grid"):
        grid_sidelobe_fraction(beam)  # 2.5 FWHM = 82' > 60'
    with pytest.raises(SidelobeError, match="at most one"):
        grid_sidelobe_fraction(beam, radius_fwhm=1.0, radius_arcmin=20.0)
    with pytest.raises(SidelobeError, match="beyond"):
        grid_sidelobe_fraction(beam, radius_arcmin=40.0, beyond=1.0)
    wide = grid_sidelobe_fraction(beam, radius_arcmin=30.0)
    more = grid_sidelobe_fraction(beam, radius_arcmin=30.0, beyond=0.01)
    assert 1 - more.f_sl == pytest.approx((1 - wide.f_sl) * 0.99, rel=1e-12)
    lobe = grid_sidelobe_fraction(beam, contour_db=-20.0)  # r ~ 1.29 FWHM = 42'
    assert "-20 dB contour" in lobe.boundary and lobe.f_sl < wide.f_sl


def test_beam_model_read_from_tod_attrs(models_dir):
    attrs = {
        "beam_kind": "grid",
        "grid_source": str(models_dir / "beams" / "realistic_30ghz.toml"),
        "grid_model": "physical_optics",
        "x_star_nominal": -5.6594e-2,
        "y_star_nominal": 7.3964e-2,
        "sidelobe_fraction": 0.0,
    }
    model = beam_model_from_tod_attrs(attrs)
    assert model["model"] == "physical_optics" and model["beyond"] == 0.0
    res = sidelobe_from_beam_model(model)
    assert 0 < res.f_sl < 0.01 and res.f_sl_err > 0 and "2.5 FWHM" in res.boundary
    assert beam_model_from_tod_attrs({"beam_kind": "gaussian"}) is None
    # the data were made with the grid as the whole pattern: f_sl counts the grid only
    assert model["whole_pattern"] == "grid"
    beam = physical_optics_beam(
        dataclasses.replace(
            load_physical_optics(attrs["grid_source"]), x_star=-5.6594e-2, y_star=7.3964e-2
        )
    )
    parseval = sidelobe_from_beam_model({**model, "whole_pattern": "model"})
    omega_grid = float(beam.power.sum()) * beam.du_rad * beam.dv_rad
    # same main beam, two totals: (1 - f_model) / (1 - f_grid) = Omega_grid / Omega_parseval
    ratio = (1.0 - parseval.f_sl) / (1.0 - res.f_sl)
    assert ratio == pytest.approx(omega_grid / beam.meta["omega_total_sr"], rel=1e-12)
    assert parseval.f_sl > res.f_sl * 1.5  # the physical optics puts power beyond the grid
    with pytest.raises(SidelobeError, match="whole_pattern"):
        sidelobe_from_beam_model({**model, "whole_pattern": "sky"})
    with pytest.raises(SidelobeError, match="not found"):
        sidelobe_from_beam_model({**model, "path": str(models_dir / "nope.toml")})


def test_budget_takes_f_sl_from_the_beam_model(models_dir):
    """Draws whose data name a physical-optics beam: the budget's f_sl and its error are
    the beam model's (a note says so); a given f_sl overrides it."""
    from beaminfer.products.budget import BeamDraws, tb_budget

    model = {
        "path": str(models_dir / "beams" / "realistic_30ghz.toml"),
        "model": "physical_optics",
        "x_star": -5.6594e-2,
        "y_star": 7.3964e-2,
        "beyond": 0.002,
    }
    expect = sidelobe_from_beam_model(model)
    rng = np.random.default_rng(1)
    n = 2000
    draws = BeamDraws(
        14.0 * np.exp(1e-4 * rng.standard_normal(n)),
        35.8 * np.exp(1e-4 * rng.standard_normal((n, 1))),
        ("Jupiter I",),
        ("jupiter",),
        (6.3e8,),
        disc="oblate",
        meta={"beam_model": model, "sim_sidelobe_fraction": 0.002},
    )
    kw = {"presets": (), "n_mc": 1 << 12}
    res = tb_budget([draws], **kw)
    assert res["inputs"]["sidelobe_fraction"] == pytest.approx(expect.f_sl, rel=1e-12)
    assert res["inputs"]["sidelobe_rel_error"] == pytest.approx(expect.rel_err, rel=1e-12)
    assert any("from the beam model" in note and "2.5 FWHM" in note for note in res["notes"])
    # the beyond-the-grid power is in it: 1 - f = (1 - beyond) Omega_main / Omega_total
    assert expect.f_sl > 0.002
    given = tb_budget([draws], sidelobe_fraction=0.0, **kw)
    ratio = res["targets"][0]["t_b_k"]["central"] / given["targets"][0]["t_b_k"]["central"]
    assert ratio == pytest.approx(1.0 / (1.0 - expect.f_sl), rel=1e-9)
    moved = dict(draws.meta, beam_model={**model, "path": str(models_dir / "gone.toml")})
    res = tb_budget([BeamDraws(**{**draws.__dict__, "meta": moved})], **kw)
    assert res["inputs"]["sidelobe_fraction"] == 0.002
    assert any("beam model failed" in note for note in res["notes"])
