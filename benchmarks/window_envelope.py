"""The run's window for ``--model auto``: the envelope of the LOO-equivalent models (issue 17).

``python benchmarks/window_envelope.py [--scenario models/paper_realistic_alpha80.toml]
[--models elliptical hermite6 hermite7 hermite8] [--seeds 0 1 2] [--lmax 800] [--nuts]``

Per simulation seed (default: the scenario's seed): simulate, fit each model (MAP-Laplace,
``workflow.select.laplace_posterior``, 2 x 500 draws; ``--nuts``: NUTS 2 x (300 + 500)),
compare them by PSIS-LOO (``beaminfer.compare``: ``selected``, the richest LOO-equivalent
model, and ``agreement["loo_equivalent"]``), and compute through the product path what
``beaminfer run --model auto`` writes: ``envelope_window_result`` of the LOO-equivalent
models (the kept model's own ``window_result`` beside it), both truth-checked against the
input beam found through the posterior's embedded scenario (the grid's ducc0 transform or
the Gaussian's closed form, about the centroid) at every l up to where the median B_l^2
reaches 1e-3. Prints per seed and window: multipoles outside the 68 %, 95 % and simultaneous
95 % bands, the 95 % and simultaneous half-widths (relative to the median) at l = 100, 300,
600, and which model sets the envelope's edges; ``--out`` writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "models" / "paper_realistic_alpha80.toml"
AT_L = (100, 300, 600)


def summary(result: dict) -> dict:
    """A window result's truth check (counts, l ranges) and half-widths at :data:`AT_L`.

    Parameters
    ----------
    result : dict
        ``window_result`` or ``envelope_window_result``.

    Returns
    -------
    dict
        ``checked_up_to_l``, ``outside_*`` (count and first/last l), ``half_width95_pct``,
        ``half_width_sim95_pct`` per l of :data:`AT_L`.
    """
    st, t = result.stats, result.truth_check
    q = st.bl2
    out = {"model": result.settings["model"], "checked_up_to_l": t.get("checked_up_to_l")}
    for key in ("outside_68", "outside_95", "outside_simultaneous_95"):
        miss = t.get(key, [])
        out[key] = {"count": len(miss), "first_last": [miss[0], miss[-1]] if miss else []}
    for name, lo, hi in (
        ("half_width95_pct", "lo95", "hi95"),
        ("half_width_sim95_pct", "slo95", "shi95"),
    ):
        out[name] = {
            str(x): round(float(50 * (q[hi][x] - q[lo][x]) / q["median"][x]), 4)
            for x in AT_L
            if x <= st.ell[-1]
        }
    return out


def main(argv=None) -> int:
    """Run the study and print its numbers."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(SCENARIO))
    ap.add_argument(
        "--models", nargs="+", default=["elliptical", "hermite6", "hermite7", "hermite8"]
    )
    ap.add_argument("--seeds", nargs="+", type=int, default=[None])
    ap.add_argument("--lmax", type=int, default=800)
    ap.add_argument("--nuts", action="store_true", help="NUTS 2 x (300 + 500) instead of Laplace")
    ap.add_argument("--out", default=None, help="write the numbers as JSON here")
    args = ap.parse_args(argv)

    import beaminfer
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.formats.provenance import version_record
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.products.combine.envelope import envelope_window_result
    from beaminfer.products.window.products import window_result
    from beaminfer.runtime import configure
    from beaminfer.workflow.select import laplace_posterior

    configure()
    rows = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            (ds,) = beaminfer.simulate_scenario(Path(args.scenario).resolve(), seed=seed)
            paths = {}
            for model in args.models:
                if args.nuts:
                    idata = beaminfer.sample([ds], model, chains=2, draws=500, warmup=300, seed=0)
                else:
                    bm = build_model([ds], model)
                    idata = laplace_posterior(
                        bm, fit_map(bm, strict=False), chains=2, draws=500, seed=0
                    )
                paths[model] = write_posterior(idata, Path(tmp) / f"posterior_{model}.nc")
            comp = beaminfer.compare(list(paths.values()))
            equiv = list(comp.agreement.get("loo_equivalent", [comp.selected]))
            t1 = time.perf_counter()
            env = envelope_window_result(
                [paths[m] for m in equiv], lmax=args.lmax, what="LOO-equivalent models"
            )
            t_env = time.perf_counter() - t1
            kept = window_result([paths[comp.selected]], lmax=args.lmax)
        row = {
            "seed": seed,
            "selected": comp.selected,
            "loo_equivalent": equiv,
            "envelope": summary(env),
            "edges": env.settings["envelope"]["edges"],
            "simultaneous_c": env.settings["envelope"]["simultaneous_c"],
            "kept_model": summary(kept),
            "envelope_s": round(t_env, 2),
            "seed_s": round(time.perf_counter() - t0, 1),
        }
        rows.append(row)
        print(json.dumps(row))
    if args.out:
        rec = {"version": version_record(), "date": time.strftime("%Y-%m-%d"), "args": vars(args)}
        Path(args.out).write_text(json.dumps(rec | {"rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
