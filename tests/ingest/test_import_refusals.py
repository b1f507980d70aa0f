"""Imports that must be refused before any work (issue 28): a ``--gap-days`` that would
cut every sample (or every scan) into a transit of its own, and litebird_sim files with
NaN spacecraft positions or pointings, refused as the generic reader refuses them."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from helpers import ROOT

from beaminfer.errors import BeamInferError

LBS_FILE = ROOT / "tests" / "data" / "litebird_jupiter.h5"
LBS_DETECTOR = "L1-040_demo"


@pytest.fixture(scope="module")
def lbs_ext():
    from beaminfer.ingest.litebird import read_litebird

    return read_litebird(LBS_FILE, LBS_DETECTOR)


@pytest.mark.parametrize("gap_days", [1e-9, 1e-5, 0.0, -1.0, float("nan"), float("inf")])
def test_a_gap_shorter_than_two_samples_is_refused_before_the_cut(lbs_ext, gap_days):
    """1e-9 d (86 us) and 1e-5 d (0.86 s) are shorter than two steps of the file's 1 Hz:
    refused, naming the step, before a sample is cut (it used to write a file per sample)."""
    from beaminfer.ingest import convert

    with pytest.raises(BeamInferError) as exc:
        convert.transit_datasets(lbs_ext, "jupiter", gap_days=gap_days)
    text = str(exc.value)
    assert "--gap-days" in text and "\n" not in text, text
    if gap_days in (1e-9, 1e-5):
        assert "shorter than two sample steps (2 s)" in text, text


def test_a_gap_that_cuts_a_transit_into_pieces_is_refused(lbs_ext, monkeypatch):
    """A gap above two samples but below the time between scans (about 4100 s here) cuts
    the transit at every scan (46 pieces at 3 s): beyond the bound on transits per
    import (lowered to 10 here) it is refused with their number; the default finds one."""
    from beaminfer.ingest import convert

    (one,) = convert.transit_datasets(lbs_ext, "jupiter")
    assert one.sizes["sample"] == 1418
    assert len(convert.transit_datasets(lbs_ext, "jupiter", gap_days=3.0 / 86400)) == 46
    monkeypatch.setattr(convert, "MAX_TRANSITS", 10)
    with pytest.raises(BeamInferError, match="splits the kept samples into 46 transits") as e:
        convert.transit_datasets(lbs_ext, "jupiter", gap_days=3.0 / 86400)
    assert "more than 10; the smallest has" in str(e.value)


def test_import_gap_days_tiny_is_one_line_and_writes_nothing(tmp_path, capsys):
    from beaminfer.cli import main

    out = tmp_path / "out"
    argv = ["import", "litebird", str(LBS_FILE), "--detector", LBS_DETECTOR]
    rc = main([*argv, "--gap-days", "1e-9", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "shorter than two sample steps" in err
    assert not out.exists()


def _edited(tmp_path, name, change):
    path = tmp_path / "obs.h5"
    shutil.copy(LBS_FILE, path)
    with h5py.File(path, "a") as f:
        change(f)
    return path


def _nan_rows(dataset: str, rows=slice(4000, 4010)):
    def change(f):
        values = f[dataset][()]
        values[rows] = np.nan
        f[dataset][...] = values

    return change


def _nan_pointings(f):
    ang = np.zeros((1, f["tod"].shape[1], 3))
    ang[0, :, 0] = np.pi / 2
    ang[0, 100, 1] = np.nan
    f.create_dataset("pointings", data=ang)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (_nan_rows("spacecraft_position_km"), "'spacecraft_position_km' has 30 NaN/inf values"),
        (_nan_rows("spacecraft_position_km", slice(None)), "'spacecraft_position_km' has"),
        (
            _nan_rows("pointing_provider_rot_quaternion"),
            "'/pointing_provider_rot_quaternion' has 40 NaN/inf values",
        ),
        (_nan_rows("rot_quaternion_0000", slice(None)), "'/rot_quaternion_0000' has 4 NaN/inf"),
        (_nan_pointings, "'pointings' has 1 NaN/inf values"),
    ],
)
def test_litebird_nan_positions_and_pointings_are_refused(tmp_path, change, words):
    """NaN spacecraft positions or pointings in a litebird_sim file: refused on one line
    naming the dataset and the count, as the generic reader refuses them (they used to
    drop 984 of the 1418 in-patch samples without a word)."""
    from beaminfer.ingest.litebird import read_litebird

    path = _edited(tmp_path, "obs.h5", change)
    with pytest.raises(BeamInferError) as exc:
        read_litebird(path, LBS_DETECTOR)
    text = str(exc.value)
    assert words in text and "\n" not in text, text


def _generic_with_nan_position(path, n=400):
    """A small generic external TOD (docs/ingest.md) whose sample 5 has a NaN position."""
    import xarray as xr

    from beaminfer.ingest.generic import FORMAT_NAME, FORMAT_VERSION

    pos = np.tile([1.5e8, 0.0, 0.0], (n, 1))
    pos[5] = np.nan
    one = ("sample",)
    xr.Dataset(
        {
            "time": (one, np.arange(n) * 0.01),
            "theta": (one, np.full(n, 1.5)),
            "phi": (one, np.linspace(0, 0.1, n)),
            "psi": (one, np.zeros(n)),
            "signal": (one, np.zeros(n)),
            "spacecraft_position_km": (("sample", "xyz"), pos),
        },
        attrs={
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "detector": "det_a",
            "time_scale": "UTC",
            "time_epoch": "2026-03-01T00:00:00",
            "pointing_frame": "ecliptic",
            "signal_unit": "mK_RJ",
            "noise_sigma": 0.2,
        },
    ).to_netcdf(path, engine="h5netcdf")
    return path


def test_generic_and_litebird_refuse_nan_positions_alike(tmp_path):
    """The same class of input, the same refusal: both name the column and its count."""
    from beaminfer.ingest.generic import read_generic
    from beaminfer.ingest.litebird import read_litebird

    generic = _generic_with_nan_position(tmp_path / "g.nc")
    lbs = _edited(tmp_path, "l.h5", _nan_rows("spacecraft_position_km", slice(5, 6)))
    messages = []
    for read, path in ((read_generic, generic), (read_litebird, lbs)):
        with pytest.raises(BeamInferError) as exc:
            read(path, None) if read is read_generic else read(path, LBS_DETECTOR)
        messages.append(str(exc.value).split(": ", 1)[1])
    assert messages[0] == messages[1] == "variable 'spacecraft_position_km' has 3 NaN/inf values"
