"""Which beam model do the data prefer? PSIS-LOO over the rings of a transit.

Simulates a scenario's first transit in memory (by default paper Jupiter I, whose beam
is the elliptical Gaussian of Eq. 1), samples the elliptical Gaussian and a
Gauss-Hermite model (``--hermite`` order) with NUTS (``beaminfer.sample``), and compares
them with leave-one-ring-out PSIS-LOO (``beaminfer.compare``). Prints ArviZ's comparison
table, the largest Pareto k, whether the simpler model's window and flux agree with the
richer one's, the line ``loo-equivalent: ...`` (the models within 2 dse of the best) and
last ``selected: MODEL`` (the richest of them, docs/window.md). On a Gaussian input the
Gaussian is LOO-equivalent to the Hermite model and agrees with it; on the physical-optics
beam (``--scenario models/paper_realistic_alpha80.toml``) the Hermite model wins outright.

    python examples/model_comparison.py [--scenario S.toml] [--hermite 3] [--draws 1000]
"""

from __future__ import annotations

from pathlib import Path

from _common import parser

import beaminfer
from beaminfer.products.compare.compute import format_table

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Sample two beam models of one transit and compare them."""
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(ROOT / "models/paper_jupiter1_elliptical.toml"))
    p.add_argument("--hermite", type=int, default=3, help="Gauss-Hermite order (3-8)")
    args = p.parse_args()
    tod = beaminfer.simulate_scenario(args.scenario)[0]
    models = ["elliptical", f"hermite{args.hermite}"]
    posteriors = [
        beaminfer.sample(
            [tod], model, chains=args.chains, draws=args.draws, warmup=args.warmup, seed=1
        )
        for model in models
    ]
    comparison = beaminfer.compare(posteriors)
    print(format_table(comparison))
    equivalent = comparison.agreement.get("loo_equivalent", [comparison.selected])
    print(f"loo-equivalent: {', '.join(equivalent)}")
    print(f"selected: {comparison.selected}")


if __name__ == "__main__":
    main()
