"""The campaign's task plan: detectors by channel, tasks sized by cost, the costliest first."""

from __future__ import annotations

import dataclasses

import pytest
from ensembles import LFI_PLANE as LFI
from ensembles import tiny_campaign_config as tiny_config

from beaminfer.config.focalplane import load


def _cfg(names=()):
    return dataclasses.replace(tiny_config(), detectors=tuple(names))


def test_lfi_plan_keeps_channels_together_and_balances():
    from beaminfer.workflow.campaign.plan import plan_tasks

    cfg = _cfg()
    names = [d.name for d in load(LFI).detectors]
    tasks = plan_tasks(cfg, names, 11)
    flat = [n for _, t in tasks for n in t]
    assert sorted(flat) == sorted(names) and len(flat) == len(set(flat))  # each once
    channel = {d.name: d.channel for d in load(LFI).detectors}
    assert all(len({channel[n] for n in t}) == 1 for _, t in tasks)
    assert all(len(t) <= 11 for _, t in tasks)
    costs = [c for c, _ in tasks]
    assert costs == sorted(costs, reverse=True)
    # 12 radiometers at 70 GHz in batches of at most 11: two tasks of 6, not 11 and 1
    assert sorted(len(t) for _, t in tasks if channel[t[0]] == "70GHz") == [6, 6]
    # batch 1: one task per detector, still the costliest first
    singles = plan_tasks(cfg, names, 1)
    assert len(singles) == 22 and all(len(t) == 1 for _, t in singles)
    assert {channel[singles[0][1][0]]} <= {"44GHz", "30GHz"}


def test_cost_estimate_follows_the_simulated_sample_counts():
    """The estimate (patch area x sample rate) against the samples the simulator draws
    for a 70 GHz and a 30 GHz radiometer (beam widths 13' and 33', rates 78.8 and
    32.5 Hz)."""
    from beaminfer.workflow.campaign.compute import DetectorRunner
    from beaminfer.workflow.campaign.plan import detector_cost

    cfg = _cfg(["LFI18M", "LFI27M"])
    runner = DetectorRunner(cfg)
    n, cost = {}, {}
    for name in ("LFI18M", "LFI27M"):
        det = runner.detectors[name]
        _, datasets = runner.simulate(det)
        n[name] = sum(ds.sizes["sample"] for ds in datasets)
        cost[name] = detector_cost(cfg.scenario, det, cfg.patch_sigmas)
    ratio_sim = n["LFI27M"] / n["LFI18M"]
    assert ratio_sim > 1.5  # the 30 GHz radiometer's transit holds more samples
    assert cost["LFI27M"] / cost["LFI18M"] == pytest.approx(ratio_sim, rel=0.15)
