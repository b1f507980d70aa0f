"""Full-rate noise estimate (Welch-Whittle) on an independently synthesised continuous scan.

The TODs come from :mod:`psd_synthesis` (a documented spectral synthesis of 1/f noise
and a closed-form Gaussian transit), not from beaminfer's simulator (issue 29).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from psd_synthesis import continuous_transit, one_over_f_noise

from beaminfer.cli import main
from beaminfer.errors import BeamInferError
from beaminfer.formats.tod import write_tod
from beaminfer.products.noise import estimate_dataset, read_noise, welch_spectrum, whittle_fit
from beaminfer.products.noise.welch import runs

RADIUS = math.radians(6 * 14.0 * math.sqrt(1.15) / 60.0)


def test_synthesis_has_the_documented_psd():
    """The generator's periodogram averages to P(f) (the test's reference is itself tested)."""
    rng = np.random.default_rng(3)
    rate, sigma, fk = 10.0, 1.5, 0.5
    n = 4096
    x = np.array([one_over_f_noise(rng, n, rate, sigma, fk, 1.0) for _ in range(200)])
    per = (
        2.0
        * np.abs(np.fft.rfft(x * np.hanning(n), axis=1)) ** 2
        / (rate * np.sum(np.hanning(n) ** 2))
    )
    f = np.fft.rfftfreq(n, 1 / rate)
    p = 2 * sigma**2 / rate * (1 + fk / f[1:])
    band = (f[1:] > 0.05) & (f[1:] < 4.0)
    ratio = per.mean(axis=0)[1:][band] / p[band]
    assert abs(np.mean(ratio) - 1) < 0.03


@pytest.mark.parametrize(("f_knee", "seed"), [(0.1, 11), (1.0, 12)])
def test_welch_whittle_recovers_knee(f_knee, seed):
    ds = continuous_transit(seed, f_knee_hz=f_knee)
    spec, est = estimate_dataset(ds, RADIUS)
    assert est.method == "welch-whittle" and spec.n_masked > 0
    assert abs(est.f_knee_hz / f_knee - 1) < 0.25
    assert abs(est.f_knee_hz - f_knee) < 4 * est.f_knee_err_hz
    assert abs(est.sigma_mk / 2.0 - 1) < 0.03
    assert abs(est.sigma_mk - 2.0) < 4 * est.sigma_err_mk
    assert abs(est.slope - 1.0) < 4 * est.slope_err
    assert est.f_knee_significant and est.delta_chi2_white > 100


def test_white_noise_is_not_called_1_over_f():
    ds = continuous_transit(5, f_knee_hz=1e-6)
    _, est = estimate_dataset(ds, RADIUS)
    assert not est.f_knee_significant
    assert abs(est.sigma_mk / 2.0 - 1) < 0.03


def test_gaps_and_flags_are_masked_not_bridged():
    t = np.r_[np.arange(100), np.arange(150, 300), np.arange(300, 400)] * 0.1
    good = np.ones(t.size, bool)
    good[260:270] = False  # flagged
    pieces = runs(t, good, 0.1)
    assert [p.size for p in pieces] == [100, 160, 80]  # the time gap, then the flags
    assert all(np.all(good[p]) and np.allclose(np.diff(t[p]), 0.1) for p in pieces)
    ds = continuous_transit(7, f_knee_hz=0.1)
    flags = ds.flags.values.copy()
    flags[5000:9000] = 1  # a flagged stretch with a huge glitch in it
    ds["flags"] = ("sample", flags)
    ds["total_mk"] = ("sample", np.where(flags > 0, 1e6, ds.total_mk.values))
    spec = welch_spectrum(ds, RADIUS)
    est = whittle_fit(spec)
    assert spec.n_masked >= 4000
    assert abs(est.sigma_mk / 2.0 - 1) < 0.03 and abs(est.f_knee_hz / 0.1 - 1) < 0.3


def test_cli_noise_on_a_tod_without_phase_step(tmp_path, capsys):
    """``beaminfer noise`` on an imported-like TOD: no 'phase_step_rad', no true beam."""
    ds = continuous_transit(21, f_knee_hz=1.0)
    for key in [k for k in ds.attrs if k.startswith("true_")]:
        del ds.attrs[key]
    assert "phase_step_rad" not in ds.attrs
    tod = write_tod(ds, tmp_path / "imported.nc")
    # without a beam width the radius must be given, and the message says how
    assert main(["noise", str(tod), "--out", str(tmp_path)]) != 0
    assert "--radius-arcmin" in capsys.readouterr().err
    assert main(["noise", str(tod), "--out", str(tmp_path), "--prior-sigma-arcmin", "14"]) == 0
    out = capsys.readouterr().out
    assert "Welch-Whittle" in out and "1/f detected" in out
    doc = read_noise(tmp_path / "noise_imported.json")
    est = doc["estimate"]
    assert doc["selection"]["method"] == "welch" and est["method"] == "welch-whittle"
    assert abs(est["f_knee_hz"] - 1.0) < 0.25
    assert est["f_knee_err_hz"] > 0 and est["sigma_err_mk"] > 0 and est["slope_err"] > 0
    with pytest.raises(BeamInferError, match="noise method"):
        estimate_dataset(ds, RADIUS, method="fourier")
