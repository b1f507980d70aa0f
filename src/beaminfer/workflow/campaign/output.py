"""The campaign's products: the results table (CSV, netCDF) and the T_b budget per channel.

The T_b of each planet in each channel combines every transit of every detector of the
channel (:func:`~beaminfer.products.budget.compute.tb_budget` with ``same_tb``): the
detectors' beam terms are independent, the calibration error is one per channel
(``calibration_scope = "channel"``: common to every radiometer of the channel, not
averaged down), the radii and distances common to the planet.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from beaminfer.formats.files import atomic_path, write_json_atomic, write_text_atomic
from beaminfer.formats.provenance import version_attrs, version_record
from beaminfer.products.budget.compute import tb_budget
from beaminfer.products.budget.draws import BeamDraws
from beaminfer.workflow.campaign.compute import PARAMS, CampaignConfig

OUTPUT_NAMES = ("results.csv", "results.nc", "channels.json")


def table_rows(results: list[dict]) -> list[dict]:
    """One flat row per detector: identity, verdict, truth/mean/sd/z of each parameter."""
    rows = []
    for rec in results:
        row = {
            "name": rec["name"],
            "channel": rec["channel"],
            "frequency_ghz": rec["frequency_ghz"],
            "x_star_nominal": rec["x_star_nominal"],
            "y_star_nominal": rec["y_star_nominal"],
            "status": rec.get("status", "failed"),
            "noise": rec.get("noise", ""),
            "converged": bool(rec.get("converged", False)),
            "max_r_hat": rec.get("max_r_hat", math.nan),
            "min_ess_bulk": rec.get("min_ess_bulk", math.nan),
            "min_ess_tail": rec.get("min_ess_tail", math.nan),
            "divergences": rec.get("divergences", -1),
            "chi2_dof_map": rec.get("chi2_dof_map", math.nan),
            "max_abs_z": rec.get("max_abs_z", math.nan),
            "wall_s": rec.get("wall_s", math.nan),
        }
        for p in PARAMS:
            st = rec.get("params", {}).get(p, {})
            for k in ("truth", "mean", "sd", "z"):
                row[f"{p}_{k}"] = st.get(k, math.nan)
        rows.append(row)
    return rows


def write_table(results: list[dict], out_dir, cfg: CampaignConfig) -> list[Path]:
    """``results.csv`` and ``results.nc`` (detector dimension; transit r_k on its own)."""
    import pandas as pd
    import xarray as xr

    out_dir = Path(out_dir)
    df = pd.DataFrame(table_rows(results))
    csv = write_text_atomic(out_dir / "results.csv", df.to_csv(index=False, float_format="%.8g"))
    ds = xr.Dataset.from_dataframe(df.set_index("name"))
    ds = ds.rename({"name": "detector"})
    n_tr = max((len(r.get("transits", [])) for r in results), default=0)
    rk = np.full((len(results), n_tr, 3), np.nan)
    for i, rec in enumerate(results):
        for k, t in enumerate(rec.get("transits", [])):
            rk[i, k] = (t["r_k_mk"]["truth"], t["r_k_mk"]["mean"], t["r_k_mk"]["sd"])
    events = next((r["transits"] for r in results if r.get("transits")), [])
    ds["r_k_mk"] = (("detector", "transit", "stat"), rk)
    ds = ds.assign_coords(
        transit=[t["event"] for t in events] or list(range(n_tr)), stat=["truth", "mean", "sd"]
    )
    ds["converged"] = ds["converged"].astype("int8")  # h5netcdf refuses booleans
    ds.attrs.update(version_attrs())
    ds.attrs.update(
        campaign_seed=cfg.seed,
        scenario_toml=cfg.scenario_toml,
        focal_plane_toml=cfg.focal_plane_toml,
        nuts=str(cfg.nuts.to_dict()),
        model=cfg.model,
        noise=cfg.noise,
        tods=cfg.tod_dir or "simulated",
    )
    with atomic_path(out_dir / "results.nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return [csv, out_dir / "results.nc"]


def beam_draws(rec: dict):
    """The :class:`~beaminfer.products.budget.draws.BeamDraws` of one detector's result."""
    d, trs = rec["draws"], rec["transits"]
    return BeamDraws(
        sigma_arcmin=np.asarray(d["sigma_arcmin"]),
        r_k_mk=np.asarray(d["r_k_mk"]),
        events=tuple(f"{rec['name']} {t['event']}" for t in trs),
        planets=tuple(t["planet"] for t in trs),
        mean_distance_km=tuple(t["mean_distance_km"] for t in trs),
        disc=rec.get("disc") or None,
        label=rec["name"],
        meta={
            "model": rec.get("model", ""),
            "truth_t_b_k": tuple(t["t_b_k"] for t in trs),
            "sim_sidelobe_fraction": rec.get("sidelobe_fraction"),
            "ephemeris": rec.get("ephemeris"),
        },
        sphere_factor=np.asarray(d["sphere_factor"]),
        plane_factor=np.asarray(d["plane_factor"]) if "plane_factor" in d else None,
        sub_latitude_deg=tuple(t["sub_latitude_deg"] for t in trs),
        radiometers=tuple(rec["name"] for _ in trs),
    )


def channel_budgets(results: list[dict], *, calibration: float = 0.01, n_mc: int = 1 << 16):
    """T_b per planet per channel, with its budget (one calibration error per channel).

    Parameters
    ----------
    results : list of dict
        Detector results; failed ones are left out.
    calibration : float
        1-sigma relative calibration error of a channel.
    n_mc : int
        Monte Carlo draws of each budget.

    Returns
    -------
    dict
        ``channels``: per channel its detectors and, per planet, the combined T_b
        (median, sd, 68/95 % intervals, input, coverage) and the budget rows.
    """
    out = {}
    by_channel: dict[str, list[dict]] = {}
    for rec in results:
        if rec.get("status") == "ok":
            by_channel.setdefault(rec["channel"], []).append(rec)
    for channel, recs in by_channel.items():
        res = tb_budget(
            [beam_draws(r) for r in recs],
            same_tb=True,
            calibration=calibration,
            calibration_scope="channel",
            presets=(),
            n_mc=n_mc,
        )
        planets = {}
        combined = {t["planet"] for t in res["targets"] if t["combined"]}
        for t in res["targets"]:
            if t["planet"] in combined and not t["combined"]:
                continue  # one transit of a planet seen more than once
            planets[t["planet"]] = {
                "t_b_k": t["t_b_k"],
                "truth_t_b_k": t["truth_t_b_k"],
                "truth_in_ci68": t.get("truth_in_ci68"),
                "truth_in_ci95": t.get("truth_in_ci95"),
                "n_transits": len(t["events"]),
                "consistency": t.get("consistency"),
                "rows": [
                    {k: v for k, v in row.items() if not k.startswith("_")} for row in t["rows"]
                ],
            }
        out[channel] = {
            "frequency_ghz": recs[0]["frequency_ghz"],
            "detectors": [r["name"] for r in recs],
            "planets": planets,
            "notes": res["notes"],
        }
    return {**version_record(), "calibration": calibration, "channels": out}


def write_channels(results: list[dict], out_dir, **options) -> Path:
    """``channels.json``: :func:`channel_budgets`."""
    return write_json_atomic(Path(out_dir) / "channels.json", channel_budgets(results, **options))
