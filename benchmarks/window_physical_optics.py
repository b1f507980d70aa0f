"""The window function on the physical-optics 30 GHz beam: Gauss-Hermite vs Gaussian (issue 17).

``python benchmarks/window_physical_optics.py [--models auto | elliptical hermite4 ...]
[--order-cap 8] [--family hermite|wings] [--add-wings] [--chains 2 --warmup 300 --draws 500]
[--lmax 800] [--l-check 600] [--scenario TOML] [--seed N] [--laplace] [--figure PNG] [--out JSON]``

Simulates ``models/paper_realistic_alpha80.toml`` (Jupiter I seen through the
physical-optics stand-in of the GRASP8 30 GHz beam) and samples beam models with NUTS:
with ``--models auto`` (the default) the sequence of ``beaminfer run --model auto``
(``workflow.select.select_sequence``: elliptical, hermite3, ... until LOO stops improving or
``--order-cap``), else the models named. It ranks them by PSIS-LOO, applies the selection
rule (``products.compare.select_model``: the simplest LOO-equivalent model whose window and
r_k Omega agree with the richest LOO-equivalent model's) and, for comparison, the
fewest-parameters-within-2-dse rule alone, and compares the 68/95 % bands of each
posterior's B_l^2 with the grid beam's own B_l^2 (the ducc0 transform of the grid,
``products/window/compute.grid_window``) at every l up to ``--l-check``, under two pointing
conventions:

- ``centroid``: every window symmetrised about its beam's centroid (the product's
  convention: the model's centroid from its coefficients, the grid's from the grid);
- ``fitted centre``: each model's window about its own Gaussian centre (x*, y*) and the
  grid's about the posterior's median (x*, y*) (the pointing a map-maker using that fit
  would assign).

With more than one model it also checks the model-averaged window (``beaminfer window
--stack``, products/combine/stacking.py): the mixture of the models' centroid windows weighted
by their LOO stacking weights (the compare table's ``weight``), as ``stacked`` (centroid
convention only), and the product path's own truth check (``stacked_product``); and the
window ``run --model auto`` reports, the stacked mixture of the models the rule found
interchangeable (``run_window``; the kept model's alone when it is the only one).
The JSON's ``selection`` block names the kept model, the parsimony-only choice, the rule's
agreement record and each one's misses. ``--scenario`` takes another scenario: a Gaussian
input (``models/paper_jupiter1_elliptical.toml``) is checked against its closed-form window,
centroid convention only.

Writes a figure (B_l^2 / B_l^2(grid) - 1 with the 95 % bands) and a JSON of the numbers;
docs/window.md quotes them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "models" / "paper_realistic_alpha80.toml"
CHECK_L = (50, 100, 200, 300, 400, 500, 600)


def _windows(draws, lmax: int, centre: str) -> np.ndarray:
    from beaminfer.products.window.compute import draw_windows

    return draw_windows(draws, lmax, centre=centre)


def _sampler_checks(idata) -> dict:
    """Divergences, the largest R-hat and the smallest bulk ESS over the natural parameters."""
    import arviz as az

    post = idata.posterior
    names = [k for k in post.data_vars if post[k].dims[:2] == ("chain", "draw")]
    summ = az.summary(idata, var_names=names, kind="diagnostics")
    stats = idata.sample_stats
    return {
        "divergences": int(stats["diverging"].values.sum()),
        "max_rhat": float(summ["r_hat"].max()),
        "min_ess_bulk": float(summ["ess_bulk"].min()),
        "mean_steps": float(stats["n_steps"].values.mean()) if "n_steps" in stats else None,
    }


def _check(bl: np.ndarray, truth_bl: np.ndarray, l_check: int) -> dict:
    from beaminfer.products.compare.agreement import multipole_runs

    q = np.quantile(bl**2, [0.025, 0.15865525393145707, 0.5, 0.8413447460685429, 0.975], axis=0)
    t2 = truth_bl**2
    upto = slice(0, l_check + 1)
    out95 = np.nonzero((t2[upto] < q[0][upto]) | (t2[upto] > q[4][upto]))[0]
    out68 = np.nonzero((t2[upto] < q[1][upto]) | (t2[upto] > q[3][upto]))[0]
    return {
        "outside95_count": int(out95.size),
        "outside68_count": int(out68.size),
        "outside95_first": [int(x) for x in out95[:5]],
        "outside95_ranges": multipole_runs(out95),
        "grid_over_median_minus_1": {str(ell): float(t2[ell] / q[2][ell] - 1) for ell in CHECK_L},
        "band95_half_rel": {
            str(ell): float((q[4][ell] - q[0][ell]) / (2 * q[2][ell])) for ell in CHECK_L
        },
        "_q": q,
    }


def _jsonable(res: dict) -> dict:
    return {
        k: {kk: vv for kk, vv in v.items() if kk != "_q"} if isinstance(v, dict) else v
        for k, v in res.items()
    }


def _figure(path: Path, results: dict, truths: dict, l_check: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    # the orders 3, 5 (and others) are in the JSON, not drawn
    colours = {"elliptical": "C3", "hermite4": "C1", "hermite6": "C2", "hermite7": "C4"}
    colours["hermite8"] = "C0"
    # the wing models (hermite<n>w, beams/wings.py): dashed, in their core order's colour
    colours |= {f"{k}w": c for k, c in colours.items() if k.startswith("hermite")}
    colours["stacked"] = "k"
    for ax, conv, title in (
        (axes[0], "centroid", "about each beam's centroid (the product's convention)"),
        (axes[1], "fitted_centre", "about each model's fitted centre (x*, y*)"),
    ):
        for model, res in results.items():
            if conv not in res or model not in colours:
                continue
            q = res[conv]["_q"]
            t2 = truths[conv][model] ** 2
            ell = np.arange(q.shape[1])
            keep = ell >= 2
            c = colours.get(model, None)
            ax.fill_between(
                ell[keep], (q[0] / t2 - 1)[keep], (q[4] / t2 - 1)[keep], color=c, alpha=0.3
            )
            ls = "--" if model.endswith("w") else "-"
            ax.plot(ell[keep], (q[2] / t2 - 1)[keep], color=c, lw=1, ls=ls, label=model)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(l_check, color="k", ls=":", lw=0.8)
        ax.set_ylim(-0.05, 0.05)
        ax.set_xlim(0, l_check + 100)
        ax.set_ylabel("B_l^2(model) / B_l^2(grid) - 1")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="lower left", fontsize=8, ncol=4)
    axes[1].set_xlabel("multipole l")
    fig.suptitle(
        "Physical-optics 30 GHz beam (Jupiter I, alpha = 80 deg): posterior median and 95 % band\n"
        "of B_l^2 relative to the grid beam's own (zero line)",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _stacked(table, bls: dict, paths: list, truth_bl: np.ndarray, args) -> tuple[dict, dict]:
    """The LOO-stacked mixture's check, and the product path's (``stacked_window_result``)."""
    from beaminfer.errors import BeamInferError
    from beaminfer.products.combine.stacking import stack_windows, stacked_window_result

    names = list(bls)
    w = np.array([float(table.loc[n, "weight"]) for n in names])
    mix, counts = stack_windows([bls[n] for n in names], w / w.sum(), seed=0)
    res = {"centroid": _check(mix, truth_bl, args.l_check)}
    res["weights"] = {n: float(x) for n, x in zip(names, w / w.sum(), strict=True)}
    res["mixture_draws"] = {n: int(c) for n, c in zip(names, counts, strict=True)}
    try:
        prod = stacked_window_result(paths, lmax=args.lmax)
    except BeamInferError as exc:
        return res, {"error": str(exc)}
    st, t = prod.settings["stacking"], prod.truth_check
    out = {"models": st["models"], "weights": st["weights"], "truth_source": t.get("source")}
    if t.get("available"):
        out |= {"checked_up_to_l": t["checked_up_to_l"], "outside_95": len(t["outside_95"])}
        out["outside_68"] = len(t["outside_68"])
    return res, out


def _selection(comp, bls: dict, truth_bl: np.ndarray, args) -> dict:
    """The rule's choice, parsimony's, and the window ``run --model auto`` reports, checked."""
    from beaminfer.products.combine.stacking import stack_windows
    from beaminfer.products.compare.compute import choose

    parsimony = choose(comp.table)[0]
    window_models = comp.agreement.get("interchangeable") or [comp.selected]
    w = np.array([float(comp.table.loc[n, "weight"]) for n in window_models])
    w = np.ones_like(w) if w.sum() <= 0 else w
    mix, _ = stack_windows([bls[n] for n in window_models], w / w.sum(), seed=0)
    run_window = _check(mix, truth_bl, args.l_check)
    out = {
        "selected": comp.selected,
        "parsimony_only": parsimony,
        "agreement": comp.agreement,
        "run_window_models": window_models,
        "run_window_weights": [float(x) for x in w / w.sum()],
        "run_window": {k: v for k, v in run_window.items() if k != "_q"},
    }
    for key, name in (("selected", comp.selected), ("parsimony_only", parsimony)):
        c = _check(bls[name], truth_bl, args.l_check)
        out[f"{key}_outside95"] = c["outside95_count"]
        out[f"{key}_outside95_ranges"] = c["outside95_ranges"]
    return out


def main(argv=None) -> int:
    """Run the study, print and write its numbers."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["auto"])
    ap.add_argument("--order-cap", type=int, default=8)
    ap.add_argument(
        "--family",
        default=None,
        choices=("hermite", "wings"),
        help="--models auto: the sequence's models after the elliptical (hermite<n> or "
        "hermite<n>w; default: workflow.select.FAMILY, what run --model auto uses)",
    )
    ap.add_argument(
        "--laplace",
        action="store_true",
        help="MAP fits with Laplace draws (workflow.select.laplace_posterior) instead of NUTS: "
        "a quick look, e.g. at other simulation seeds",
    )
    ap.add_argument(
        "--add-wings",
        action="store_true",
        help="--models auto with the hermite family: also fit the kept order's hermite<n>w and "
        "compare it with the sequence's candidates (a wing stage after the sequence)",
    )
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--draws", type=int, default=500)
    ap.add_argument("--lmax", type=int, default=800)
    ap.add_argument("--l-check", type=int, default=600)
    ap.add_argument("--seed", type=int, default=None, help="simulation seed (the scenario's)")
    ap.add_argument(
        "--scenario",
        default=str(SCENARIO),
        help="a grid-beam scenario (both conventions) or a Gaussian one (its closed form, "
        "centroid convention only): e.g. models/paper_jupiter1_elliptical.toml",
    )
    figures = ROOT / "docs" / "figures"
    ap.add_argument("--figure", default=str(figures / "window_physical_optics.png"))
    ap.add_argument("--out", default=str(figures / "window_physical_optics.json"))
    args = ap.parse_args(argv)

    import beaminfer
    from beaminfer.beams.scenario import scenario_beam
    from beaminfer.config.scenario import load
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.formats.provenance import version_record
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.products.window.compute import beam_window, grid_centre_offset, grid_window
    from beaminfer.products.window.read import read_window_draws
    from beaminfer.runtime import configure
    from beaminfer.workflow.select import FAMILY, laplace_posterior, select_sequence

    configure()
    t0 = time.perf_counter()
    scenario = Path(args.scenario).resolve()
    beam = scenario_beam(load(scenario))
    is_grid = hasattr(beam, "power")
    truth_centroid = beam_window(beam, args.lmax)
    cu, cv = grid_centre_offset(beam, "centroid") if is_grid else (0.0, 0.0)
    results, truths, timing, paths = {}, {"centroid": {}, "fitted_centre": {}}, {}, {}
    bls = {}
    with tempfile.TemporaryDirectory() as tmp:
        (ds,) = beaminfer.simulate_scenario(scenario, seed=args.seed)

        def posterior_of(model):
            t = time.perf_counter()
            if args.laplace:
                bm = build_model([ds], model)
                fit = fit_map(bm, strict=False)
                idata = laplace_posterior(bm, fit, chains=args.chains, draws=args.draws, seed=0)
            else:
                idata = beaminfer.sample(
                    [ds], model, chains=args.chains, draws=args.draws, warmup=args.warmup, seed=0
                )
            timing[f"sample_{model}_s"] = round(time.perf_counter() - t, 1)
            paths[model] = write_posterior(idata, Path(tmp) / f"posterior_{model}.nc", force=True)
            draws = read_window_draws([paths[model]])
            truths["centroid"][model] = truth_centroid
            t = time.perf_counter()
            bls[model] = _windows(draws, args.lmax, "centroid")
            res = {"centroid": _check(bls[model], truth_centroid, args.l_check)}
            if is_grid:  # the grid's window about the model's fitted centre
                off = (np.median(draws.x_star) - beam.x_star, np.median(draws.y_star) - beam.y_star)
                truths["fitted_centre"][model] = grid_window(beam, args.lmax, centre=off)
                res["fitted_centre"] = _check(
                    _windows(draws, args.lmax, "gaussian"),
                    truths["fitted_centre"][model],
                    args.l_check,
                )
                res["fitted_centre_offset_from_grid_centroid_arcmin"] = [
                    float((off[0] - cu) / 2.908882086657216e-4),
                    float((off[1] - cv) / 2.908882086657216e-4),
                ]
            timing[f"windows_{model}_s"] = round(time.perf_counter() - t, 2)
            if not args.laplace:
                res["sampler"] = _sampler_checks(idata)
            results[model] = res
            print(model, json.dumps({k: v for k, v in res["centroid"].items() if k != "_q"}))
            return idata

        sequence = None
        if args.models == ["auto"]:
            family = args.family or FAMILY
            sel = select_sequence(posterior_of, args.order_cap, family=family)
            sequence = {"fitted": sel.fitted, "stop": sel.stop, "history": sel.history}
            sequence["family"] = family
            if args.add_wings and sel.selected.startswith("hermite") and family == "hermite":
                posterior_of(f"{sel.selected}w")  # the kept order with the wing profile
                sequence["added"] = f"{sel.selected}w"
        else:
            for model in args.models:
                posterior_of(model)
        comparison = None
        if len(paths) > 1:
            comp = beaminfer.compare(list(paths.values()))
            comparison = {
                "selected": comp.selected,
                "rule": comp.rule,
                "sequence": sequence,
                "selection": _selection(comp, bls, truth_centroid, args),
                "elpd_loo": {str(k): float(v) for k, v in comp.table["elpd_loo"].items()},
                "d_loo": {str(k): float(v) for k, v in comp.table["elpd_diff"].items()},
                "dse": {str(k): float(v) for k, v in comp.table["dse"].items()},
                "weight": {str(k): float(v) for k, v in comp.table["weight"].items()},
            }
            results["stacked"], comparison["stacked_product"] = _stacked(
                comp.table, bls, list(paths.values()), truth_centroid, args
            )
            truths["centroid"]["stacked"] = truth_centroid
            print("stacked", json.dumps(_jsonable(results["stacked"])))
    _figure(Path(args.figure), results, truths, args.l_check)
    summary = {
        "version": version_record(),
        "date": time.strftime("%Y-%m-%d"),
        "scenario": str(scenario.relative_to(ROOT) if scenario.is_relative_to(ROOT) else scenario),
        "nuts": "laplace" if args.laplace else f"{args.chains} x ({args.warmup} + {args.draws})",
        "seed": args.seed,
        "lmax": args.lmax,
        "l_check": args.l_check,
    }
    if is_grid:
        pu, pv = grid_centre_offset(beam, "peak")
        truth_peak = grid_window(beam, args.lmax, centre="peak")
        summary["grid_peak_from_centroid_arcmin"] = [
            (pu - cu) / 2.908882086657216e-4,
            (pv - cv) / 2.908882086657216e-4,
        ]
        summary["grid_bl2_peak_over_centroid_minus_1"] = {
            str(ell): float(truth_peak[ell] ** 2 / truth_centroid[ell] ** 2 - 1) for ell in CHECK_L
        }
    summary |= {
        "compare": comparison,
        "models": {m: _jsonable(res) for m, res in results.items()},
        "timing": timing,
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps({k: v for k, v in summary.items() if k != "models"}, indent=1))
    Path(args.out).write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
