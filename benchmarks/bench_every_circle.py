"""Every-circle correlated-noise likelihood (issue 15): MAP at most 30 s, NUTS timed.

Jupiter I (elliptical), every circle, 4.15 deg patch, 5' steps (1,374,600 samples),
1/f noise with f_knee 0.1 Hz, slope 1 (the defaults; ``--patch-deg``,
``--step-arcmin``, ``--f-knee``). Prints, apart:

1. the model build: the celerite factorisation with the likelihood's OU grid
   (``--per-decade``, default :data:`~beaminfer.instrument.noise_psd.LIKELIHOOD_PER_DECADE`,
   variances refitted to the simulator's 6-per-decade PSD; its PSD error is printed);
2. the MAP fit twice: the first includes the compilation, the second is the fit alone;
   wall and CPU time, chi2/DOF and every parameter's |MAP - input| / sd;
3. with ``--compare-per-decade 6``, the same on the simulator's own grid, and the
   difference of the two MAPs in units of sd;
4. NUTS, ``--chains`` x (``--warmup`` + ``--draws``) (default 1 x (100 + 100)): wall and
   CPU time, leapfrog steps per draw, time per step, and the projection to
   4 x (500 + 1000) at the measured time per step and steps per draw (``--draws 0``:
   skipped).

Run: python benchmarks/bench_every_circle.py [--compare-per-decade 6] [--draws 0]
(figures go to docs/benchmarks.md, section "Correlated-noise likelihood", and docs/noise.md).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def clocks():
    """(wall, CPU) seconds now."""
    return time.perf_counter(), time.process_time()


def since(start) -> dict:
    """Wall and CPU seconds since ``start`` (:func:`clocks`)."""
    wall, cpu = clocks()
    return {"wall_s": round(wall - start[0], 2), "cpu_s": round(cpu - start[1], 2)}


def simulate(args, out: Path) -> Path:
    from helpers import MODELS, simulate_one

    return simulate_one(
        MODELS / "paper_jupiter1_elliptical.toml",
        out,
        scanning={
            "sampling": "circle",
            "patch_half_width_deg": args.patch_deg,
            "sample_step_arcmin": args.step_arcmin,
        },
        noise={"white_sigma_mk": 0.17, "f_knee_hz": args.f_knee, "slope": 1.0},
    )[0]


def build(transits, per_decade: int):
    """The correlated model with the likelihood's OU grid of ``per_decade`` components."""
    from beaminfer.infer import noise_cov
    from beaminfer.infer.models import BeamModel

    t = transits[0]
    spec = noise_cov.noise_spec(t.attrs, t.time_s)
    start = clocks()
    factors = noise_cov.series_factor(spec, t.time_s, per_decade=per_decade)
    model = BeamModel("elliptical", transits, noise="correlated", noise_factors=(factors,))
    *_, psd_err = noise_cov.series_kernel(spec, np.sort(t.time_s), per_decade)
    record = {
        "per_decade": per_decade,
        "ou_components_kept": noise_cov.series_components(model.arrays[0]),
        "psd_max_rel_err": psd_err,
        "build": since(start),
    }
    return model, record


def map_fits(model, record: dict) -> dict:
    from beaminfer.infer.fit import fit_map, truth_vector

    for label in ("map_first_including_compile", "map_again"):
        start = clocks()
        fit = fit_map(model, strict=False)
        record[label] = since(start)
    sd = np.sqrt(np.diag(fit["_cov"]))
    record.update(
        map_evaluations=fit["n_evaluations"],
        chi2=fit["chi2"],
        chi2_dof=fit["chi2_dof"],
        max_abs_pull=float(np.max(np.abs((fit["_vec"] - truth_vector(model)) / sd))),
    )
    return fit


def nuts(model, fit, args) -> dict:
    from beaminfer.infer.programs import ProgramCache
    from beaminfer.infer.sample import run_nuts

    start = clocks()
    res, info = run_nuts(
        model,
        chains=args.chains,
        draws=args.draws,
        warmup=args.warmup,
        seed=0,
        progress=False,
        map_result=fit,
        program_cache=ProgramCache(),
    )
    total = since(start)
    steps = np.asarray(res.stats["n_steps"])
    timing = info["timing"]
    sampling_s = timing.get("sampling_s", timing["nuts_s_including_compile"])
    per_step = sampling_s / max(float(steps.sum()), 1.0)
    mean_steps = float(steps.mean())
    per_chain_step = per_step * args.chains  # the chains' right-hand sides share one call
    return {
        "chains": args.chains,
        "warmup": args.warmup,
        "draws": args.draws,
        "total": total,
        "timing": timing,
        "mean_leapfrog_steps_per_draw": mean_steps,
        "sampling_s_per_leapfrog_step": per_step,
        "projected_4x(500+1000)_s": 4 * per_chain_step * mean_steps * 1500,
        "divergences": int(np.asarray(res.stats["diverging"]).sum()),
    }


def main() -> None:
    from beaminfer.formats.tod import load_transits
    from beaminfer.instrument.noise_psd import LIKELIHOOD_PER_DECADE
    from beaminfer.runtime import configure

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--patch-deg", type=float, default=4.15)
    p.add_argument("--step-arcmin", type=float, default=5.0)
    p.add_argument("--f-knee", type=float, default=0.1)
    p.add_argument("--per-decade", type=int, default=LIKELIHOOD_PER_DECADE)
    p.add_argument("--compare-per-decade", type=int, default=0)
    p.add_argument("--chains", type=int, default=1)
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--draws", type=int, default=100)
    args = p.parse_args()
    configure(compile_cache=False)
    result = {
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "load_average_start": os.getloadavg(),
    }
    with tempfile.TemporaryDirectory() as d:
        start = clocks()
        transits = load_transits([simulate(args, Path(d))])
        result["simulate"] = since(start)
        model, rec = build(transits, args.per_decade)
        result["n_samples"] = model.n_data
        fit = map_fits(model, rec)
        print(json.dumps(rec, indent=1, default=float), flush=True)
        result["likelihood"] = rec
        if args.compare_per_decade:
            other, rec2 = build(transits, args.compare_per_decade)
            fit2 = map_fits(other, rec2)
            sd = np.sqrt(np.diag(fit2["_cov"]))
            rec2["map_difference_over_sd"] = ((fit["_vec"] - fit2["_vec"]) / sd).tolist()
            rec2["sd_ratio"] = (np.sqrt(np.diag(fit["_cov"])) / sd).tolist()
            print(json.dumps(rec2, indent=1, default=float), flush=True)
            result["compare"] = rec2
            del other
        if args.draws > 0:
            result["nuts"] = nuts(model, fit, args)
    result["load_average_end"] = os.getloadavg()
    print(json.dumps(result, indent=1, default=float))


if __name__ == "__main__":
    main()
