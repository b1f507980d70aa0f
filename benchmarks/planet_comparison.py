"""Our T_b and budget on scenarios set up like the published planet measurements.

For each channel (30, 44, 70 GHz) and planet (Jupiter, Saturn with its rings), every
chosen radiometer of the channel (Planck-LFI focal plane, ``models/focalplanes/lfi.toml``:
its beam, centre, NET and sample rate) sees the planet's two transits of the first survey
year in the scenario ``models/planck2015_<planet>_30ghz.toml`` (Planck's scan, August 2009
start), simulated with the published T_b. Each radiometer's two transits are MAP-fitted
together (elliptical Gaussian) and turned into Laplace draws; the channel T_b is the
budget of all transits of all its radiometers combined (``same_tb``), with the channel's
calibration error common to all of them ("channel") or one per radiometer
("radiometer"). The published values (``constants.PUBLISHED_TB``) are printed beside.

Run (writes ``planet_comparison.json`` and ``planet_comparison.md`` into --out)::

    python benchmarks/planet_comparison.py --out /tmp/planet_comparison
    python benchmarks/planet_comparison.py --channels 30 --per-channel 2   # reduced

docs/planet_comparison.md holds the table of the run it quotes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
FOCAL_PLANE = MODELS / "focalplanes" / "lfi.toml"
#: Power outside the main beam per channel: the sub- plus main-reflector spillover of
#: the LFI optical performance table (A&A 2010, article aa12837-09, Table 2; %).
SPILLOVER = {30.0: 0.24 + 0.59, 44.0: 0.074 + 0.18, 70.0: 0.17 + 0.65}
#: Calibration error of the 2015 LFI maps: "below 0.35 %" (Planck 2015 results V, as
#: summarised; per-channel figures not read): 0.35 % at each channel.
CALIBRATION = 0.0035
CHANNEL_NAMES = {30.0: "30GHz", 44.0: "44GHz", 70.0: "70GHz"}
#: Radiometers in the order the runs take them (--per-channel N takes the first N):
#: M and S arms of each horn, horns alternating so that two radiometers are two horns.
ORDER = {
    30.0: ["LFI27M", "LFI28M", "LFI27S", "LFI28S"],
    44.0: ["LFI25M", "LFI26M", "LFI25S", "LFI26S", "LFI24M", "LFI24S"],
    70.0: ["LFI18M", "LFI23M", "LFI19M", "LFI22M", "LFI20M", "LFI21M"],
}


def detector_scenario(base, det, planet: str, channel: float, seed: int):
    """The planet scenario with one detector's beam, centre, noise, sampling and T_b."""
    from beaminfer.config.scenario import with_overrides
    from beaminfer.constants import published_tb

    x, y = det.centre
    alpha = math.radians(base.scanning.alpha_deg)
    step = 360.0 * base.scanning.spin_rate_rpm * math.sin(alpha) / det.sample_rate_hz
    sig = det.beam_sigma_arcmin
    return with_overrides(
        base,
        seed=seed,
        beam={
            "sigma_arcmin": sig,
            "r": det.ellipticity,
            "eps_deg": det.psi_ell_deg,
            "x_star": x,
            "y_star": y,
            "sidelobe_fraction": SPILLOVER[channel] / 100.0,
        },
        scanning={
            "sample_step_arcmin": step,
            "patch_half_width_deg": max(1.0, 9.0 * sig * math.sqrt(det.ellipticity) / 60.0),
        },
        noise={"net_uk_sqrt_s": det.net_uk_sqrt_s, "radiometers": 1},
        targets={
            "t_b_k": {planet: published_tb(planet, channel).t_b_k},
            "ring_frequency_ghz": channel,  # the rings' T_b of this band (SATURN_RING_TB_K)
        },
        priors={"sigma_median_arcmin": sig, "centroid_x_star": x, "centroid_y_star": y},
    )


def radiometer_draws(sc, out: Path, name: str):
    """Simulate, MAP-fit both transits together, Laplace draws tagged with the radiometer."""
    from beaminfer.formats.tod import load_transits
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel
    from beaminfer.products.budget import laplace_draws
    from beaminfer.simulate.run import simulate

    paths = simulate(sc, out / name, force=True, progress=False)
    model = BeamModel("elliptical", load_transits(paths))
    fit = fit_map(model)
    draws = laplace_draws(model, fit, n_draws=4000, seed=sc.seed)
    return dataclasses.replace(draws, radiometers=(name,) * draws.n_transits), fit


def channel_row(planet: str, channel: float, per_channel: int, out: Path, n_mc: int) -> dict:
    """Our channel T_b and budget (both calibration scopes) beside the published value."""
    from beaminfer.config import focalplane
    from beaminfer.config.scenario import load
    from beaminfer.constants import PUBLISHED_TB, published_tb
    from beaminfer.products.budget import tb_budget

    fp = focalplane.load(FOCAL_PLANE)
    dets = {d.name: d for d in fp.detectors}
    base = load(MODELS / f"planck2015_{planet}_30ghz.toml")
    t0 = time.perf_counter()
    draws, chi2 = [], []
    for i, name in enumerate(ORDER[channel][:per_channel]):
        sc = detector_scenario(base, dets[name], planet, channel, base.seed + 101 * i)
        d, fit = radiometer_draws(sc, out / f"{planet}_{int(channel)}", name)
        draws.append(d)
        chi2.append(float(fit["chi2"]) / float(fit["dof"]))
    opts = {
        "calibration": CALIBRATION,
        "same_tb": True,
        "presets": (),
        "n_mc": n_mc,
        "ring_frequency_ghz": channel,
    }
    res = {s: tb_budget(draws, calibration_scope=s, **opts) for s in ("channel", "radiometer")}
    ref = published_tb(planet, channel)
    wmap = [r for (p, f), r in PUBLISHED_TB.items() if p == planet and r.source_key == "wmap"]
    wmap = min(wmap, key=lambda r: abs(r.freq_ghz - channel)) if wmap else None
    row = {
        "planet": planet,
        "channel_ghz": channel,
        "radiometers": [d.radiometers[0] for d in draws],
        "n_transits": sum(d.n_transits for d in draws),
        "chi2_dof": chi2,
        "input_t_b_k": ref.t_b_k,
        "published": {"t_b_k": ref.t_b_k, "err_k": ref.err_k, "source": ref.source},
        "wmap": None
        if wmap is None
        else {"freq_ghz": wmap.freq_ghz, "t_b_k": wmap.t_b_k, "verified": wmap.verified},
        "seconds": time.perf_counter() - t0,
    }
    for scope, r in res.items():
        tgt = r["targets"][-1]  # the combined channel T_b
        rows = {x["source"]: x for x in tgt["rows"]}
        row[scope] = {
            "t_b_k": tgt["t_b_k"]["median"],
            "sd_k": tgt["t_b_k"]["sd"],
            "ci68": tgt["t_b_k"]["ci68"],
            "sigma_pct": {k: v["sigma_pct"] for k, v in rows.items()},
            "share": {k: v["share"] for k, v in rows.items() if "share" in v},
            "notes": r["notes"],
        }
    return row


def table(rows: list[dict]) -> str:
    """Markdown table of the rows."""
    head = (
        "| planet | GHz | radiometers x transits | published T_b (K) | ours: T_b (K) | "
        "ours: sd (K) | beam | calibration | sidelobe | rings | total (%) | "
        "calibration per radiometer: sd (K) |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n"
    )
    lines = []
    for r in rows:
        c = r["channel"]
        s = c["sigma_pct"]
        pub = r["published"]
        lines.append(
            f"| {r['planet'].capitalize()} | {r['channel_ghz']:g} | "
            f"{len(r['radiometers'])} x {r['n_transits'] // len(r['radiometers'])} | "
            f"{pub['t_b_k']:.1f} +- {pub['err_k']:.1f} | {c['t_b_k']:.2f} | {c['sd_k']:.2f} | "
            f"{s.get('beam', 0):.3f} % | {s.get('calibration', 0):.3f} % | "
            f"{s.get('sidelobe', 0):.3f} % | "
            + (f"{s['rings']:.3f} % | " if "rings" in s else "- | ")
            + f"{s.get('total', 0):.3f} % | {r['radiometer']['sd_k']:.2f} |"
        )
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> None:
    """Run the comparison and write its JSON and markdown table."""
    from beaminfer.formats.provenance import version_record

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--channels", type=float, nargs="+", default=[30.0, 44.0, 70.0])
    ap.add_argument("--planets", nargs="+", default=["jupiter", "saturn"])
    ap.add_argument("--per-channel", type=int, default=2, help="radiometers per channel")
    ap.add_argument("--n-mc", type=int, default=1 << 15)
    ap.add_argument("--out", type=Path, default=Path("planet_comparison_out"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for ch in args.channels:
        for planet in args.planets:
            rows.append(channel_row(planet, ch, args.per_channel, args.out, args.n_mc))
            r = rows[-1]
            print(
                f"{planet} {ch:g} GHz: {r['channel']['t_b_k']:.2f} +- {r['channel']['sd_k']:.2f} K "
                f"(published {r['published']['t_b_k']} +- {r['published']['err_k']}) "
                f"[{r['seconds']:.0f} s]",
                flush=True,
            )
    rec = {**version_record(), "arguments": {k: str(v) for k, v in vars(args).items()}}
    (args.out / "planet_comparison.json").write_text(json.dumps({**rec, "rows": rows}, indent=1))
    (args.out / "planet_comparison.md").write_text(table(rows))
    print(table(rows))


if __name__ == "__main__":
    main()
