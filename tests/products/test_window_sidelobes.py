"""The window of main beam plus sidelobes with the sidelobe power counted once (issue 17).

B_l = (1 - f_sl) B_l(main, truncated at the budget's boundary) + f_sl B_l(sidelobes), with
B_l(sidelobes) the window of the beam model's power beyond the boundary
(products/window/sidelobes.py), against independent transforms of the whole beam.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN

SIGMA_ARCMIN = 14.0


def _hankel(profile, rho_max_rad: float, lmax: int, n: int = 6000) -> np.ndarray:
    """Flat-sky B_l of a circular profile b(rho): int b J0(k rho) rho / int b rho."""
    from scipy.special import j0, roots_legendre

    x, w = roots_legendre(n)
    rho = 0.5 * rho_max_rad * (x + 1.0)
    wr = 0.5 * rho_max_rad * w * rho * profile(rho)
    ell = np.arange(lmax + 1, dtype=np.float64)
    k = np.sqrt(ell * (ell + 1.0))
    return (j0(np.outer(k, rho)) @ wr) / wr.sum()


# -- a circular Gaussian grid beam with a ring of power beyond the boundary -------------------
def test_ring_beyond_the_boundary_is_counted_once(tmp_path):
    """Main beam (the Gaussian's closed form) plus the window of the grid's power beyond
    2.5 FWHM equals the Hankel transform of the whole beam to 1e-4; the old (1 - f_sl) form,
    which puts that power at window 0, misses by > 1e-3 at l ~ 30-100."""
    from beaminfer.beams.sidelobe import grid_sidelobe_fraction
    from beaminfer.instrument.grid_beam import GridBeam
    from beaminfer.products.window.compute import gaussian_window, with_sidelobes
    from beaminfer.products.window.sidelobes import model_sidelobes

    s = SIGMA_ARCMIN * RAD_PER_ARCMIN
    rho0, width, amp = 110.0 * RAD_PER_ARCMIN, 8.0 * RAD_PER_ARCMIN, 1e-3

    def profile(rho):
        return np.exp(-0.5 * (rho / s) ** 2) + amp * np.exp(-0.5 * ((rho - rho0) / width) ** 2)

    axis = np.arange(-150, 151) * RAD_PER_ARCMIN
    power = profile(np.hypot(axis[:, None], axis[None, :]))
    path = GridBeam(axis, axis.copy(), power, 0.0, 0.0).to_grasp(tmp_path / "ring.grd")
    model = {"path": str(path), "model": "grasp", "x_star": 0.0, "y_star": 0.0, "beyond": 0.0}
    lmax = 1000
    f_sl = grid_sidelobe_fraction(GridBeam.from_grasp(path)).f_sl  # what the budget takes
    # independently: the ring's share of the plane integral (the Gaussian's beyond 82' is 1e-15)
    ring = amp * width * math.sqrt(2 * math.pi) * rho0
    assert f_sl == pytest.approx(ring / (s * s + ring), rel=2e-3)
    side = model_sidelobes(model, lmax, f_sl)
    assert side.treatment == "beam model"
    assert side.radius_rad == pytest.approx(2.5 * 2.3548 * s, rel=2e-3)  # 2.5 FWHM
    assert side.f_grid == pytest.approx(f_sl, rel=2e-3) and abs(side.f_beyond_grid) < 1e-4

    whole = _hankel(profile, 150 * RAD_PER_ARCMIN, lmax)
    gauss = gaussian_window(s, s, lmax)
    combined = with_sidelobes(gauss, f_sl, side.bl)
    old = with_sidelobes(gauss, f_sl)
    top = int(np.nonzero(whole <= 1e-3)[0][0])
    assert top > 800
    assert np.max(np.abs(combined - whole)[: top + 1]) < 1e-4
    assert np.max(np.abs(old - whole)[20:101]) > 1e-3
    assert combined[0] == 1.0


# -- the truncated Gauss-Hermite window against a brute-force transform -----------------------
def test_truncated_hermite_window_is_the_transform_of_the_truncated_beam():
    """hermite_windows(rho_cut_rad=R) = a direct polar quadrature of the model's response
    (infer.physics.hermite_response) inside R about the beam's numerical centroid."""
    from scipy.special import j0

    from beaminfer.beams import shapelets
    from beaminfer.infer.physics import hermite_response
    from beaminfer.products.window.hermite import hermite_windows

    order, s = 4, SIGMA_ARCMIN * RAD_PER_ARCMIN
    g1, g2 = 0.15, -0.05
    rng = np.random.default_rng(4)
    coeffs = {k: float(rng.normal(0, 0.04)) for k in shapelets.coefficient_names(order)}
    coeffs["a30"] = 0.08  # coma: the centroid is off the Gaussian's centre
    cut = 3.0 * s
    lmax = 900

    def beam(x, y):
        return hermite_response(x, y, s, g1, g2, coeffs, order, np)

    # the centroid of the whole beam, numerically (Cartesian grid to 12 sigma)
    ax = np.linspace(-12 * s, 12 * s, 1201)
    bx = beam(ax[:, None], ax[None, :])
    cx, cy = (bx.sum(1) @ ax) / bx.sum(), (bx.sum(0) @ ax) / bx.sum()
    assert math.hypot(cx, cy) > 0.05 * s
    # polar quadrature about it: Gauss-Legendre in rho on [0, R], uniform in phi
    x, w = np.polynomial.legendre.leggauss(300)
    rho = 0.5 * cut * (x + 1.0)
    phi = 2 * np.pi * np.arange(512) / 512
    b = beam(cx + rho[:, None] * np.cos(phi), cy + rho[:, None] * np.sin(phi)).mean(axis=1)
    wr = 0.5 * cut * w * rho * b
    ell = np.arange(lmax + 1.0)
    ref = (j0(np.outer(np.sqrt(ell * (ell + 1)), rho)) @ wr) / wr.sum()

    c1 = {k: np.array([v]) for k, v in coeffs.items()}
    got = hermite_windows([SIGMA_ARCMIN], [g1], [g2], c1, order, lmax, rho_cut_rad=cut)[0]
    full = hermite_windows([SIGMA_ARCMIN], [g1], [g2], c1, order, lmax)[0]
    top = int(np.nonzero(ref**2 <= 1e-3)[0][0])
    assert np.max(np.abs(got - ref)[: top + 1]) < 1e-6
    assert np.max(np.abs(full - ref)[: top + 1]) > 1e-3  # the cut matters at 3 sigma
    # a cut beyond the model's grid (10 sigma_+) changes nothing
    far = hermite_windows([SIGMA_ARCMIN], [g1], [g2], c1, order, lmax, rho_cut_rad=1.0)[0]
    assert np.max(np.abs(far - full)) < 1e-12


# -- the run's window on the physical-optics beam ---------------------------------------------
@pytest.fixture(scope="module")
def realistic_tod(sim_dir):
    from helpers import shared_transit

    return shared_transit(sim_dir, "realistic")


@pytest.mark.slow  # > 20 s on 2 shared cores (--durations)
def test_physical_optics_window_counts_the_grid_wings_once(realistic_tod, tmp_path):
    """hermite8 (MAP-Laplace) on paper_realistic_alpha80 with the budget's f_sl from the
    beam model the TOD names. The old form (1 - f_sl) misses the grid's B_l^2 at low l.
    Counted once, with the pattern the simulator normalised to (the grid), the 95 % band
    covers the grid's B_l^2 at every l to the 1e-3 point. With the model's Parseval total
    instead (a real instrument's pattern, 1.9e-4 of its power beyond the 150' grid at window
    0) the band covers that whole beam, and sits low against the grid alone by twice it."""
    from helpers import MODELS, map_fit

    from beaminfer.beams.sidelobe import (
        beam_model_from_tod_attrs,
        sidelobe_from_beam_model,
    )
    from beaminfer.config.scenario import load
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.formats.tod import read_tod
    from beaminfer.instrument.realistic import load_grid_beam
    from beaminfer.products.window.compute import grid_window
    from beaminfer.products.window.products import window_result
    from beaminfer.workflow.select import laplace_posterior

    model, fit = map_fit(realistic_tod, "hermite8")
    post = tmp_path / "posterior.nc"
    write_posterior(laplace_posterior(model, fit, chains=2, draws=250, seed=1), post)
    beam_model = beam_model_from_tod_attrs(read_tod(realistic_tod).attrs)
    budget = sidelobe_from_beam_model(beam_model)  # the f_sl the run's budget takes
    lmax = 700
    grid = load_grid_beam(load(MODELS / "paper_realistic_alpha80.toml"))
    truth2 = grid_window(grid, lmax) ** 2
    remainder = 1.0 - grid.omega_main_sr / grid.meta["omega_total_sr"]  # Parseval, off grid
    assert 1.5e-4 < remainder < 2.5e-4 and 0.5 * remainder < budget.f_sl < 3 * remainder

    def band(f_sl, **kw):
        res = window_result([post], lmax=lmax, sidelobe_fraction=f_sl, **kw)
        q = res.stats.bl2
        return res, q["lo95"], q["hi95"], q["median"], res.stats.l_floor

    def outside(t2, lo, hi, top):
        return np.nonzero(((t2 < lo) | (t2 > hi))[1 : top + 1])[0] + 1

    rel = budget.rel_err
    old, lo, hi, _, top = band(budget.f_sl, sidelobe_rel_error=rel)
    assert old.settings["sidelobes"]["treatment"] == "far"
    assert outside(truth2, lo, hi, top)[:10].tolist() == list(range(1, 11))

    new, lo, hi, med, top = band(budget.f_sl, sidelobe_rel_error=rel, sidelobe_beam=beam_model)
    rec = new.settings["sidelobes"]
    assert rec["treatment"] == "beam model" and rec["radius_arcmin"] == pytest.approx(82.36, 1e-3)
    assert abs(rec["f_beyond_grid"]) < 1e-12  # all of f_sl lies on the grid
    assert top > 600
    assert outside(truth2, lo, hi, top).size == 0
    assert new.truth_check["outside_95"] == []

    # the physical optics' whole pattern (Parseval): the off-grid part at window 0
    real = {**beam_model, "whole_pattern": "model"}
    f_real = sidelobe_from_beam_model(real)
    res, lo, hi, med, top = band(f_real.f_sl, sidelobe_rel_error=rel, sidelobe_beam=real)
    assert res.settings["sidelobes"]["f_beyond_grid"] == pytest.approx(remainder, rel=1e-6)
    whole_model2 = truth2 * np.where(np.arange(lmax + 1) > 0, (1.0 - remainder) ** 2, 1.0)
    assert outside(whole_model2, lo, hi, top).size == 0
    assert np.median(truth2[1:21] / med[1:21] - 1) == pytest.approx(2 * remainder, rel=0.1)


def test_a_number_only_keeps_the_far_approximation_and_a_foreign_fsl_is_not_matched(tmp_path):
    """--sidelobe-fraction alone: B_l = (1 - f_sl) B_l(main); an f_sl that is not the beam
    model's falls back to that, with a note."""
    from beaminfer.instrument.grid_beam import GridBeam
    from beaminfer.products.window.compute import with_sidelobes
    from beaminfer.products.window.sidelobes import sidelobe_treatment

    side, note = sidelobe_treatment(0.02, 50)
    assert side.treatment == "far" and note is None and side.radius_rad is None
    bl = np.linspace(1.0, 0.5, 51)
    got = with_sidelobes(bl, 0.02, side.bl)
    assert got[0] == 1.0 and np.allclose(got[1:], 0.98 * bl[1:], rtol=0, atol=1e-15)
    s = SIGMA_ARCMIN * RAD_PER_ARCMIN
    axis = np.arange(-120, 121) * RAD_PER_ARCMIN
    power = np.exp(-0.5 * (np.hypot(axis[:, None], axis[None, :]) / s) ** 2) + 1e-6
    path = GridBeam(axis, axis.copy(), power, 0.0, 0.0).to_grasp(tmp_path / "g.grd")
    side, note = sidelobe_treatment(0.02, 50, {"path": str(path), "model": "grasp"})
    assert side.treatment == "far" and "not the beam model's" in note
