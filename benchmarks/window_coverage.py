"""Coverage of the window function's credible bands over an ensemble (issue 17).

``python benchmarks/window_coverage.py [--n-sims 50] [--ell 300] [--out FILE.json]``
simulates paper Jupiter I with seeds first..first+N-1 (elliptical beam, the scenario's noise),
samples each with NUTS, computes the beam window B_l^2 of its posterior, and counts
how often the 68 % and 95 % bands contain the input beam's B_l^2 at multipole ``ell``
(and at every l up to B_l^2 = 1e-3). A calibrated posterior gives 68 +- 10 % and
95 +- 5 % over 50 simulations (binomial sd 6.6 and 3.1 points).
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
SCENARIO = ROOT / "models" / "paper_jupiter1_elliptical.toml"


def main(argv=None) -> int:
    """Run the ensemble and print the coverage fractions."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-sims", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--ell", type=int, default=300)
    ap.add_argument("--lmax", type=int, default=800)
    ap.add_argument("--chains", type=int, default=2)
    ap.add_argument("--draws", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import beaminfer
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.products.window.products import window_result
    from beaminfer.runtime import configure

    configure()
    rows, t0 = [], time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.first_seed, args.first_seed + args.n_sims):
            (ds,) = beaminfer.simulate_scenario(SCENARIO, seed=seed)
            idata = beaminfer.sample(
                [ds],
                chains=args.chains,
                draws=args.draws,
                warmup=args.warmup,
                seed=seed,
            )
            path = Path(tmp) / f"posterior_{seed}.nc"
            write_posterior(idata, path, force=True)
            res = window_result([path], lmax=args.lmax)
            q, truth = res.stats.bl2, res.truth**2
            row = {"seed": seed}
            for name in ("68", "95"):
                lo, hi = q[f"lo{name}"][args.ell], q[f"hi{name}"][args.ell]
                row[f"covered{name}_at_ell"] = bool(lo <= truth[args.ell] <= hi)
                row[f"outside{name}_count"] = len(res.truth_check[f"outside_{name}"])
            rows.append(row)
            print(json.dumps(row), flush=True)
    n = len(rows)
    summary = {
        "beaminfer_version": beaminfer.__version__,
        "date": time.strftime("%Y-%m-%d"),
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "seeds": [args.first_seed, args.first_seed + n - 1],
        "nuts": f"{args.chains} x ({args.warmup} + {args.draws})",
        "ell": args.ell,
        "n_sims": n,
        "coverage68_at_ell": float(np.mean([r["covered68_at_ell"] for r in rows])),
        "coverage95_at_ell": float(np.mean([r["covered95_at_ell"] for r in rows])),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(summary))
    if args.out:
        Path(args.out).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
