"""``beaminfer campaign``: every detector of a focal plane, on Dask, then the table and the page.

:func:`campaign` runs (or finishes) the detectors
(:func:`~beaminfer.workflow.campaign.run.run_campaign`), then writes ``results.csv``,
``results.nc``, ``channels.json`` (T_b per planet per channel, with its budget) and
``focalplane.html``, and ``campaign.json`` recording the inputs and the provenance.
"""

from __future__ import annotations

import time
from importlib.resources import files
from pathlib import Path

from beaminfer.config.focalplane import load as load_focal_plane
from beaminfer.config.scenario import load as load_scenario
from beaminfer.formats.files import write_json_atomic
from beaminfer.formats.provenance import version_record
from beaminfer.report.focalplane import build_page
from beaminfer.workflow.campaign.compute import CampaignConfig
from beaminfer.workflow.campaign.engine import NutsSettings
from beaminfer.workflow.campaign.export import write_detector_scenarios
from beaminfer.workflow.campaign.output import channel_budgets, write_table

#: The campaign scenario used when none is given (package data; also models/lfi_campaign.toml).
DEFAULT_SCENARIO = "lfi_campaign.toml"


def make_config(
    focal_plane,
    scenario=None,
    *,
    detectors=(),
    chains: int = 4,
    draws: int = 1000,
    warmup: int = 300,
    model: str = "elliptical",
    seed: int = 0,
    patch_sigmas: float | None = None,
    noise: str = "auto",
    tods=None,
    order_cap: int | None = None,
) -> CampaignConfig:
    """The :class:`CampaignConfig` of a focal-plane file and a scenario file (both checked).

    ``noise`` is the campaign's noise model (``auto``, ``white``, ``correlated``:
    :data:`~beaminfer.workflow.campaign.compute.NOISE_CHOICES`); ``tods`` a folder of
    imported TODs (``TODS/NAME/<planet>_<n>.nc``), None: simulate them; ``model`` a kind
    of :func:`beaminfer.beams.registry.choices` or ``auto`` (up to ``order_cap``).
    """
    fp = load_focal_plane(focal_plane)
    fp.select(tuple(detectors))  # names checked now, with the file named
    sc = load_scenario(scenario or _default_scenario())
    extra = {} if patch_sigmas is None else {"patch_sigmas": patch_sigmas}
    if order_cap is not None:
        extra["order_cap"] = order_cap
    return CampaignConfig(
        fp.text,
        sc.text,
        detectors=tuple(detectors),
        nuts=NutsSettings(chains, draws, warmup),
        model=model,
        seed=seed,
        noise=noise,
        tod_dir=str(Path(tods).resolve()) if tods else "",
        **extra,
    )


def write_scenarios(cfg: CampaignConfig, out_dir) -> list[Path]:
    """Write ``out_dir/scenarios/NAME.toml``: each detector's scenario with its noise seed.

    ``beaminfer simulate OUT/scenarios/NAME.toml --out TODS/NAME`` then writes the TODs
    the campaign simulates for NAME; ``beaminfer campaign --tods TODS`` reads them.
    """
    return write_detector_scenarios(cfg, Path(out_dir) / "scenarios")


def _default_scenario() -> str:
    return str(files("beaminfer") / "data" / "scenarios" / DEFAULT_SCENARIO)


def campaign(cfg: CampaignConfig, out_dir, *, calibration: float = 0.01, **run_options) -> dict:
    """Run the campaign into ``out_dir`` and write its products; returns a summary.

    Parameters
    ----------
    cfg : CampaignConfig
        The campaign.
    out_dir : path-like
        Its folder.
    calibration : float
        Relative calibration error of a channel, for the T_b budgets.
    **run_options
        Keyword arguments of :func:`~beaminfer.workflow.campaign.run.run_campaign`.

    Returns
    -------
    dict
        Counts, verdicts, the worst detector, the T_b per channel and the files.
    """
    from beaminfer.workflow.campaign.run import run_campaign

    t0 = time.perf_counter()
    results = run_campaign(cfg, out_dir, **run_options)
    wall = time.perf_counter() - t0
    out = Path(out_dir)
    files = write_table(results, out, cfg)
    channels = channel_budgets(results, calibration=calibration)
    files.append(write_json_atomic(out / "channels.json", channels))
    files.append(build_page(results, channels, out, title=cfg.focal_plane.name))
    ok = [r for r in results if r.get("status") == "ok"]
    summary = {
        **version_record(),
        "focal_plane": cfg.focal_plane.name,
        "settings": cfg.settings(),
        "n_detectors": len(results),
        "n_ok": len(ok),
        "n_converged": sum(bool(r.get("converged")) for r in results),
        "max_abs_z": max((r["max_abs_z"] for r in ok), default=None),
        "worst": max(ok, key=lambda r: r["max_abs_z"])["name"] if ok else None,
        "wall_s_this_run": wall,
        "tb": {
            ch: {
                pl: {
                    "median_k": t["t_b_k"]["median"],
                    "sd_k": t["t_b_k"]["sd"],
                    "input_k": t["truth_t_b_k"],
                    "input_in_ci95": t.get("truth_in_ci95"),
                }
                for pl, t in c["planets"].items()
            }
            for ch, c in channels["channels"].items()
        },
        "files": [str(p) for p in files],
    }
    write_json_atomic(out / "campaign.json", summary)
    return summary


def summary_text(summary: dict) -> str:
    """A few lines for the terminal."""
    lines = [
        f"{summary['n_detectors']} detectors: {summary['n_ok']} fitted, "
        f"{summary['n_converged']} converged; worst {summary['worst']} "
        f"(max |z| {summary['max_abs_z'] or float('nan'):.2f})"
    ]
    for ch, planets in summary["tb"].items():
        for pl, t in planets.items():
            lines.append(
                f"{ch} {pl}: T_b {t['median_k']:.2f} +- {t['sd_k']:.2f} K (input {t['input_k']}, "
                f"in 95 %: {t['input_in_ci95']})"
            )
    lines += summary["files"]
    return "\n".join(lines)
