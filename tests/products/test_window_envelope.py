"""The envelope window of alternative beam models and the simultaneous 95 % band (issue 17).

References are built independently in numpy: each posterior's B_l = exp(-l (l + 1) sigma^2
/ 2) draws (circular Gaussian at the pole), their quantiles, and c of the simultaneous band
from the draws of one mode.
"""

from __future__ import annotations

import hashlib
import json

import arviz as az
import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.products.combine.envelope import envelope_window_products, envelope_window_result
from beaminfer.products.window.compute import BANDS, simultaneous_band, window_stats
from beaminfer.products.window.pipeline import truth_check
from beaminfer.products.window.products import window_result

LMAX = 520
QS = {"median": 0.5} | {f"{s}{n}": q for n, lo, hi in BANDS for s, q in (("lo", lo), ("hi", hi))}


def _posterior(tmp_path, name, sigma_mean, *, draws=100, files=("tod.nc",), seed=0):
    """A posterior of model ``name``, a circular beam (r = 1) at the pole, 2 chains."""
    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(seed)
    sig = rng.normal(sigma_mean, 0.05, (2, draws))
    post = {"sigma_arcmin": sig, "r": np.ones_like(sig), "eps_deg": np.zeros_like(sig)}
    idata = az.from_dict(posterior=post)
    attrs = idata.posterior.attrs
    attrs.update(model=name, x_star_nominal=0.0, y_star_nominal=0.0, files=list(files))
    return write_posterior(idata, tmp_path / f"posterior_{name}.nc"), idata


def _bl2(idata):
    """Each draw's B_l^2 = exp(-l (l + 1) sigma^2), in numpy."""
    sig = idata.posterior["sigma_arcmin"].values.reshape(-1) * RAD_PER_ARCMIN
    ell = np.arange(LMAX + 1)
    return np.exp(-np.outer(sig**2, ell * (ell + 1)))


def _sim_band(x):
    """median +- c sd, c the 95 % quantile of max_l |x - median| / sd (l with sd > 0)."""
    med, sd = np.median(x, axis=0), x.std(axis=0, ddof=1)
    t = (np.abs(x[:, 1:] - med[1:]) / sd[1:]).max(axis=1)
    c = np.quantile(t, 0.95)
    return med - c * sd, med + c * sd


def test_envelope_edges_are_the_models_quantiles_min_maxed(tmp_path):
    """Two posteriors (200 and 100 draws): the envelope's bands are numpy's quantiles of each
    model's B_l^2 min/max'd; the median and sd those of the mixture, model B's draws twice."""
    pa, ia = _posterior(tmp_path, "a", 20.0, draws=100, seed=1)
    pb, ib = _posterior(tmp_path, "b", 20.3, draws=50, seed=2)
    res = envelope_window_result([pa, pb], lmax=LMAX, n_modes=3)
    q = res.stats.bl2
    xa, xb = _bl2(ia), _bl2(ib)
    for key, level in QS.items():
        if key == "median":
            continue
        qa, qb = np.quantile(xa, level, axis=0), np.quantile(xb, level, axis=0)
        want = np.minimum(qa, qb) if key.startswith("lo") else np.maximum(qa, qb)
        np.testing.assert_allclose(q[key], want, rtol=1e-12, atol=1e-300)
    mix = np.concatenate([xa, xb, xb])
    np.testing.assert_allclose(q["median"], np.median(mix, axis=0), rtol=1e-12)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = mix.std(axis=0, ddof=1) / np.median(mix, axis=0)
    np.testing.assert_allclose(res.stats.frac_err_bl2[1:], frac[1:], rtol=1e-9)
    (la, ha), (lb, hb) = _sim_band(xa), _sim_band(xb)
    np.testing.assert_allclose(q["slo95"], np.minimum(la, lb), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(q["shi95"], np.maximum(ha, hb), rtol=1e-9, atol=1e-15)
    # the models disagree at l = 400 by more than their widths: the envelope spans both
    at = 400
    for x in (xa, xb):
        assert q["lo95"][at] <= np.quantile(x, 0.025, axis=0)[at]
        assert np.quantile(x, 0.975, axis=0)[at] <= q["hi95"][at]
    env = res.settings["envelope"]
    assert res.settings["model"] == "envelope: a + b"
    assert env["models"] == ["a", "b"] and env["n_draws_per_model"] == [200, 100]
    assert env["mixture_draws_per_model"] == 200 and res.n_draws == 400
    for rec, path in zip(env["posteriors"], (pa, pb), strict=True):
        assert rec["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    upto = res.stats.l_floor
    edges = env["edges"]
    # b (wider beam) is below a at every l >= 1: it sets every lower edge, a every upper one
    assert edges[1]["lowest_lo95"] == upto and edges[0]["highest_hi95"] == upto
    assert all(sum(e[k] for e in edges) == upto for k in edges[0] if k != "model")
    assert any("envelope of the alternative beam models' windows: a, b" in n for n in res.notes)


def test_one_model_envelope_is_exactly_its_own_window(tmp_path):
    """With f_sl drawn per draw (seeded) too: every band, the median, the modes."""
    pa, _ = _posterior(tmp_path, "a", 20.0, seed=1)
    opts = {"lmax": LMAX, "sidelobe_fraction": 0.01, "sidelobe_rel_error": 0.3, "seed": 7}
    one = window_result([pa], **opts).stats
    env = envelope_window_result([pa], **opts).stats
    for attr in ("bl", "bl2"):
        a, b = getattr(one, attr), getattr(env, attr)
        assert set(a) == set(b)
        for key in a:
            np.testing.assert_array_equal(b[key], a[key])
    np.testing.assert_array_equal(env.frac_err_bl2, one.frac_err_bl2)
    np.testing.assert_array_equal(env.eigenvalues, one.eigenvalues)
    np.testing.assert_array_equal(env.eigenvectors, one.eigenvectors)
    assert env.simultaneous_c == (one.simultaneous_c,) and env.n_draws == one.n_draws


def test_simultaneous_band_one_mode_and_coverage():
    """x_l = m_l + a_l z: the band is median +- c a_l sd(z), c from z alone, i.e. the
    pointwise 95 % band widened by c / 1.96; it holds >= 95 % of draws at every l at once,
    and for independent l (white draws) c is the quantile of the largest of n |z|."""
    from scipy.special import ndtri

    n, n_l = 20000, 40
    z = ndtri((np.arange(n) + 0.5) / n)[np.random.default_rng(0).permutation(n)]
    ell = np.arange(n_l)
    m, a = np.exp(-ell / 10.0), 0.01 * (1 + ell) / n_l
    x = m + np.outer(z, a)
    lo, hi = simultaneous_band(x)
    t = np.abs(z - np.median(z)) / z.std(ddof=1)
    c = np.quantile(t, 0.95)
    np.testing.assert_allclose(hi - np.median(x, axis=0), c * a * z.std(ddof=1), rtol=1e-9)
    np.testing.assert_allclose(np.median(x, axis=0) - lo, c * a * z.std(ddof=1), rtol=1e-9)
    p_lo, p_hi = np.quantile(x, 0.025, axis=0), np.quantile(x, 0.975, axis=0)
    np.testing.assert_allclose((hi - lo) / (p_hi - p_lo), c / 1.96, rtol=2e-3)
    assert abs(c - 1.96) < 0.01
    inside = np.all((x >= lo) & (x <= hi), axis=1).mean()
    assert 0.95 <= inside < 0.951
    # white draws: 40 independent l, c ~ the 95 % point of the largest of 40 |z| (3.2)
    w = 1.0 + 0.01 * np.random.default_rng(1).standard_normal((4000, n_l))
    lo, hi = simultaneous_band(w)
    assert np.all((w >= lo) & (w <= hi), axis=1).mean() >= 0.95
    c_white = ndtri(0.5 + 0.5 * 0.95 ** (1 / n_l))
    c_got = (hi - lo).mean() / 2 / 0.01
    assert abs(c_got - c_white) < 0.1 and c_white > 3.0


def test_window_products_carry_the_simultaneous_band(tmp_path):
    """Every window (here one posterior) has BL2_SLO95/BL2_SHI95 holding >= 95 % of its
    draws at every l, c in window.json, and the truth check lists l outside it."""
    from astropy.io import fits

    from beaminfer.products.window.products import window_products

    pa, ia = _posterior(tmp_path, "a", 20.0, draws=300, seed=3)
    out = tmp_path / "w"
    window_products([pa], out, lmax=LMAX)
    with fits.open(out / "window.fits") as hdul:
        cols = hdul["BANDS"].columns.names
        lo, hi = hdul["BANDS"].data["BL2_SLO95"], hdul["BANDS"].data["BL2_SHI95"]
    assert cols[:2] == ["L", "BL_MEDIAN"] and {"BL2_SLO95", "BL2_SHI95"} <= set(cols)
    x = _bl2(ia)
    assert np.all((x >= lo - 1e-15) & (x <= hi + 1e-15), axis=1).mean() >= 0.95
    js = json.loads((out / "window.json").read_text())
    assert 1.5 < js["simultaneous_95"]["c"] < 3.0
    assert "bl2_simultaneous95" in js["at_l"]["100"]
    header = (out / "window.csv").read_text().splitlines()
    assert "BL2_SLO95" in next(h for h in header if h.startswith("L,"))
    stats = window_stats(np.sqrt(x))
    truth2 = stats.bl2["median"].copy()
    truth2[50] = stats.bl2["shi95"][50] * (1 + 1e-9)
    check = truth_check(np.sqrt(truth2), stats)
    assert check["outside_simultaneous_95"] == [50]


@pytest.mark.parametrize(("case", "match"), [("files", "same TODs"), ("tod", "a TOD")])
def test_bad_input_is_refused_and_nothing_is_written(tmp_path, case, match):
    pa, _ = _posterior(tmp_path, "a", 20.0, seed=1)
    if case == "files":
        pb, _ = _posterior(tmp_path, "b", 20.3, seed=2, files=("other_tod.nc",))
    else:
        from helpers import MODELS, simulate_one

        pb = simulate_one(MODELS / "paper_jupiter1_elliptical.toml", tmp_path / "sim")[0]
    out = tmp_path / "out"
    with pytest.raises(BeamInferError, match=match) as exc:
        envelope_window_products([pa, pb], out, lmax=LMAX)
    assert "\n" not in str(exc.value)
    assert not out.exists()


def test_run_window_step_writes_the_envelope_and_the_cli_too(tmp_path, capsys):
    """``run --model auto``'s window step with two candidates, the report's notes; one
    candidate: the kept model's own window; ``beaminfer window --envelope``."""
    from beaminfer.cli import main
    from beaminfer.report.results import window_section
    from beaminfer.workflow.steps import window_step

    pa, _ = _posterior(tmp_path, "wide", 20.0, seed=1)
    pb, _ = _posterior(tmp_path, "wider", 20.3, seed=2)
    params = {"lmax": LMAX, "sidelobe_fraction": None, "sidelobe_rel_error": None}
    params |= {"n_modes": 3, "seed": 0}
    out = tmp_path / "run"
    out.mkdir()
    window_step(pb, out, params, [pa, pb])
    js = json.loads((out / "window.json").read_text())
    assert js["settings"]["model"] == "envelope: wide + wider"
    assert [p["path"] for p in js["settings"]["envelope"]["posteriors"]] == [str(pa), str(pb)]
    assert "stacking" not in js["settings"] and len(js["simultaneous_95"]["c"]) == 2
    text = window_section(out)
    assert "envelope of the LOO-equivalent models" in text
    assert 'id="window-envelope"' in text and "wide, wider" in text
    window_step(pb, out, params, [pb])
    js = json.loads((out / "window.json").read_text())
    assert "envelope" not in js["settings"] and js["settings"]["model"] == "wider"
    cli_out = tmp_path / "cli"
    argv = ["window", str(pa), str(pb), "--envelope", "--lmax", str(LMAX), "--out", str(cli_out)]
    assert main(argv) == 0
    js = json.loads((cli_out / "window.json").read_text())
    assert js["settings"]["envelope"]["models"] == ["wide", "wider"]
    # one or the other: a usage error, exit 2 (the command returns it, issue 28)
    assert main([*argv, "--stack", "--force"]) == 2
    assert "not allowed with" in capsys.readouterr().err
