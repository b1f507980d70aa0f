"""Scenario input that used to pass silently or crash (issue 14): each is refused with a
one-line BeamInferError naming the problem, and a random scenario is either accepted and
simulates, or refused with BeamInferError, never another exception."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from beaminfer.config.scenario import load, loads
from beaminfer.errors import BeamInferError, ScenarioError

MODELS = Path(__file__).resolve().parents[2] / "models"
BASE = (MODELS / "paper_jupiter1_elliptical.toml").read_text()


def _with(section: str, line: str) -> str:
    assert f"[{section}]" in BASE
    return BASE.replace(f"[{section}]", f"[{section}]\n{line}", 1)


def _strip_key(text: str, section: str, key: str) -> str:
    out, inside = [], False
    for ln in text.splitlines():
        if ln.startswith("["):
            inside = ln.strip() == f"[{section}]"
        if inside and ln.split("=")[0].strip() == key:
            continue
        out.append(ln)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize(
    "section,line,needle",
    [
        ("targets", "t_b_k = { jupiter = true }", "targets.t_b_k.jupiter"),
        ("targets", "t_b_k = { jupiter = -3.0 }", "targets.t_b_k.jupiter"),
        ("targets", "transits = [true]", "targets.transits"),
        ("targets", "transits = []", "targets.transits must not be empty"),
        ("targets", "transits = [1, 1]", "must not repeat"),
        ("targets", "transits = [1.5]", "targets.transits"),
        ("targets", "planets = [3]", "targets.planets"),
        ("scanning", "spin_rate_rpm = 1e-9", "longer than the pointing period"),
        ("beam", "sigma_arcmin = 300.0", "too wide for scanning.patch_half_width_deg"),
    ],
)
def test_bad_values_are_refused(section, line, needle):
    text = _strip_key(BASE, section, line.split("=")[0].strip())
    text = text.replace(f"[{section}]", f"[{section}]\n{line}", 1)
    with pytest.raises(ScenarioError) as err:
        loads(text, "s.toml")
    assert needle in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("table", ["validate", "realistic_beam", "nosie"])
def test_tables_nobody_reads_are_refused(table):
    with pytest.raises(ScenarioError, match=f"unknown key '{table}'"):
        loads(BASE + f"\n[{table}]\nn = 3\n", "s.toml")


def test_binary_file_is_a_one_line_error(tmp_path):
    p = tmp_path / "binary.toml"
    p.write_bytes(bytes(range(256)))
    with pytest.raises(ScenarioError, match="not a TOML text file"):
        load(p)


def test_transit_cut_by_the_mission_window_is_refused(tmp_path):
    from beaminfer.simulate.run import simulate

    sc = loads(BASE.replace("duration_days = 365.25", "duration_days = 30.0"), "cut.toml")
    assert sc.mission.duration_days == 30.0
    with pytest.raises(BeamInferError, match="patch misses the planet"):
        simulate(sc, tmp_path / "out", force=True, progress=False)
    assert not any((tmp_path / "out").glob("*.nc")) if (tmp_path / "out").exists() else True


# -- fuzz: one key of the paper scenario replaced by a random value ----------------------

_RAW = tomllib.loads(BASE)
_KEYS = [(sec, key) for sec, tab in _RAW.items() if isinstance(tab, dict) for key in tab]
_VALUES = st.one_of(
    st.booleans(),
    st.integers(min_value=-10, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.text(max_size=8),
    st.lists(st.integers(min_value=-2, max_value=4), max_size=3),
    st.lists(st.sampled_from(["jupiter", "saturn", "mars"]), max_size=3),
    st.dictionaries(st.sampled_from(["jupiter", "saturn"]), st.floats(-10, 500), max_size=2),
)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(_KEYS), value=_VALUES)
@example(key=("beam", "x_star"), value=1.3407807929942597e154)  # x**2 overflowed
def test_random_values_are_accepted_or_refused_cleanly(key, value):
    section, name = key
    text = _strip_key(BASE, section, name).replace(
        f"[{section}]", f"[{section}]\n{name} = {_toml_value(value)}", 1
    )
    try:
        loads(text, "fuzz.toml")
    except BeamInferError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    duration=st.floats(1.0, 400.0),
    patch=st.floats(0.3, 6.0),
    sigma=st.floats(3.0, 40.0),
)
def test_accepted_scenarios_simulate_or_refuse_cleanly(tmp_path_factory, duration, patch, sigma):
    from beaminfer.config.scenario import with_overrides
    from beaminfer.simulate.run import simulate

    try:
        sc = with_overrides(
            loads(BASE, "base.toml"),
            mission={"duration_days": duration},
            scanning={"patch_half_width_deg": patch},
            beam={"sigma_arcmin": sigma},
        )
        paths = simulate(sc, tmp_path_factory.mktemp("fz"), force=True, progress=False)
    except BeamInferError as exc:
        assert "\n" not in str(exc)
        return
    assert len(paths) == 1
