"""The window's sidelobe treatments on the physical-optics 30 GHz beam (issue 17).

``python benchmarks/window_sidelobes.py [--models hermite8 elliptical] [--draws 250]
[--lmax 700] [--out JSON]``

Simulates ``models/paper_realistic_alpha80.toml``, fits each model (MAP, strict off) and
draws its MAP-Laplace posterior (2 chains, ``--draws`` each, seed 1), then windows it with
the budget's f_sl (from the beam model the TOD names, its error from the model) three ways
(docs/window.md, "Main beam plus sidelobes"):

- ``far``: B_l = (1 - f_sl) B_l(main), the old form (a number-only f_sl);
- ``beam model``: main beam truncated at the budget's boundary plus the window of the
  model's grid beyond it, f_sl on the pattern the data were simulated with (the grid:
  ``whole_pattern = "grid"``, what ``beaminfer run`` does);
- ``parseval``: the same with the physical-optics model's whole pattern
  (``whole_pattern = "model"``, a model file given for real data), its power beyond the
  grid at window 0.

and prints, for each, the multipoles up to the 1e-3 point where the grid beam's B_l^2 (the
ducc0 transform of the grid) lies outside the 68 % and 95 % bands, and grid / median - 1
of B_l^2 at a few l. ``--out`` writes the numbers as JSON.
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
L_SHOW = (1, 10, 30, 50, 100, 300, 600)


def ranges(ells) -> str:
    """Consecutive multipoles as ``a-b`` ranges.

    Parameters
    ----------
    ells : sequence of int
        Increasing multipoles.

    Returns
    -------
    str
        E.g. ``"1-37, 470-477"`` (``"none"`` when empty).
    """
    from beaminfer.products.compare.agreement import multipole_runs

    runs = multipole_runs(ells)
    return ", ".join(f"{a}-{b}" if a != b else f"{a}" for a, b in runs) or "none"


def coverage(res: dict, truth2: np.ndarray) -> dict:
    """Where ``truth2`` lies outside each band of a window result, and its offsets.

    Parameters
    ----------
    res : dict
        :func:`beaminfer.products.window.products.window_result`'s result.
    truth2 : numpy.ndarray
        The grid beam's B_l^2.

    Returns
    -------
    dict
        ``l_floor``, ``outside_95``/``outside_68`` (counts and ranges), ``grid_over_median``
        and ``half_width_95`` at :data:`L_SHOW`.
    """
    st = res.stats
    q, top = st.bl2, st.l_floor
    out = {"l_floor": int(top)}
    for name in ("95", "68"):
        lo, hi = q[f"lo{name}"][1 : top + 1], q[f"hi{name}"][1 : top + 1]
        t = truth2[1 : top + 1]
        miss = (np.nonzero((t < lo) | (t > hi))[0] + 1).tolist()
        out[f"outside_{name}"] = {"count": len(miss), "ranges": ranges(miss)}
    med = q["median"]
    half = 0.5 * (q["hi95"] - q["lo95"]) / med
    out["grid_over_median"] = {str(ell): float(truth2[ell] / med[ell] - 1) for ell in L_SHOW}
    out["half_width_95"] = {str(ell): float(half[ell]) for ell in L_SHOW}
    return out


def main(argv=None) -> int:
    """Run the study and print (and optionally write) its numbers.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        0.
    """
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="+", default=["hermite8", "elliptical"])
    ap.add_argument("--draws", type=int, default=250)
    ap.add_argument("--lmax", type=int, default=700)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)

    from beaminfer.beams.sidelobe import (
        beam_model_from_tod_attrs,
        sidelobe_from_beam_model,
    )
    from beaminfer.config.scenario import load
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.formats.tod import read_tod
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model
    from beaminfer.instrument.realistic import load_grid_beam
    from beaminfer.products.window.compute import grid_window
    from beaminfer.products.window.products import window_result
    from beaminfer.simulate.run import simulate
    from beaminfer.workflow.select import laplace_posterior

    t0 = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="window_sidelobes_"))
    sc = load(SCENARIO)
    simulate(sc, work, force=True, progress=False)
    tod = work / "jupiter_1.nc"
    beam_model = beam_model_from_tod_attrs(read_tod(tod).attrs)
    budget = sidelobe_from_beam_model(beam_model)
    grid = load_grid_beam(sc)
    truth2 = grid_window(grid, args.lmax) ** 2
    real = {**beam_model, "whole_pattern": "model"}
    parseval = sidelobe_from_beam_model(real)
    report = {
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "f_sl": budget.f_sl,
        "f_sl_rel_error": budget.rel_err,
        "f_sl_parseval": parseval.f_sl,
        "off_grid_remainder": 1.0 - grid.omega_main_sr / grid.meta["omega_total_sr"],
        "models": {},
    }
    print(
        f"f_sl = {budget.f_sl:.4g} +- {100 * budget.rel_err:.3g} % (budget, the simulated "
        f"pattern); Parseval {parseval.f_sl:.4g}; off-grid remainder "
        f"{report['off_grid_remainder']:.4g}"
    )
    for kind in args.models:
        model = build_model([str(tod)], kind)
        fit = fit_map(model, strict=False)
        post = work / f"posterior_{kind}.nc"
        idata = laplace_posterior(model, fit, chains=2, draws=args.draws, seed=1)
        write_posterior(idata, post, force=True)
        rows = {}
        for name, sl, beam in (
            ("far", budget, None),
            ("beam model", budget, beam_model),
            ("parseval", parseval, real),
        ):
            res = window_result(
                [post],
                lmax=args.lmax,
                sidelobe_fraction=sl.f_sl,
                sidelobe_rel_error=sl.rel_err,
                sidelobe_beam=beam,
            )
            rows[name] = coverage(res, truth2)
            r = rows[name]
            print(
                f"{kind:10s} {name:10s} to l = {r['l_floor']}: outside 95 % "
                f"{r['outside_95']['count']:3d} ({r['outside_95']['ranges']}), outside 68 % "
                f"{r['outside_68']['count']:3d}; grid/median - 1 at l = 1, 30, 100: "
                + ", ".join(f"{r['grid_over_median'][str(ell)]:+.2e}" for ell in (1, 30, 100))
            )
        report["models"][kind] = rows
    report["wall_s"] = time.perf_counter() - t0
    print(f"{report['wall_s']:.0f} s")
    if args.out is not None:
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
