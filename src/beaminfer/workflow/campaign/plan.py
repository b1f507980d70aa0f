"""The campaign's Dask tasks: detectors grouped by compiled structure, sized by cost.

A task's detectors are fitted and sampled together (``engine.py``); its cost is set by
the samples it holds. :func:`plan_tasks` therefore

- estimates each detector's cost (:func:`detector_cost`): its transits times the samples
  of one transit, which scale as the patch area over the along-scan step (the ring step
  is the scan law's, common to all): ``patch_half_width_deg ** 2 * sample_rate_hz``;
- keeps detectors of one channel and sample rate together (their likelihood lengths, and
  so their padded program shapes, are alike), ordered by cost within the class so that
  a task's detectors are of similar length;
- cuts each class into the fewest tasks of at most ``batch_size`` detectors, of equal
  size (12 detectors in batches of 11: two of 6, not 11 and 1);
- orders the tasks longest first: the scheduler hands them out in that order
  (``run.py`` gives each its rank as Dask priority), so the long tasks start first and
  a worker that finishes early takes the small ones at the end.
"""

from __future__ import annotations

import math

from beaminfer.workflow.campaign.detector import detector_overrides


def detector_cost(sc, det, patch_sigmas: float) -> float:
    """A detector's relative cost: transits x patch area (deg^2) x sample rate (Hz).

    Parameters
    ----------
    sc : Scenario
        The campaign scenario.
    det : Detector
        The detector.
    patch_sigmas : float
        The campaign's patch half-width in major-axis sigmas.

    Returns
    -------
    float
        Proportional to the detector's likelihood samples over all its transits.
    """
    patch = detector_overrides(sc, det, patch_sigmas=patch_sigmas)["scanning"]
    n_transits = len(sc.targets.planets) * len(sc.targets.transits)
    return n_transits * patch["patch_half_width_deg"] ** 2 * det.sample_rate_hz


def plan_tasks(cfg, names, batch_size: int) -> list[tuple[float, list[str]]]:
    """The campaign's tasks for detectors ``names`` (see the module docstring).

    Parameters
    ----------
    cfg : CampaignConfig
        The campaign.
    names : sequence of str
        The detectors to run.
    batch_size : int
        The most detectors per task.

    Returns
    -------
    list of (float, list of str)
        ``(cost, detector names)`` per task, the costliest first.
    """
    sc = cfg.scenario
    dets = {d.name: d for d in cfg.focal_plane.detectors}
    cost = {n: detector_cost(sc, dets[n], cfg.patch_sigmas) for n in names}
    classes: dict[tuple, list[str]] = {}
    for n in names:
        classes.setdefault((dets[n].channel, dets[n].sample_rate_hz), []).append(n)
    tasks = []
    for members in classes.values():
        members = sorted(members, key=lambda n: -cost[n])
        size = math.ceil(len(members) / math.ceil(len(members) / batch_size))
        for i in range(0, len(members), size):
            chunk = members[i : i + size]
            tasks.append((sum(cost[n] for n in chunk), chunk))
    return sorted(tasks, key=lambda t: -t[0])
