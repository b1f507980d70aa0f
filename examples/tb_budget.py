"""The planet's T_b error budget with your own calibration and sidelobe numbers.

Reads a posterior file (``beaminfer sample``) and computes the brightness
temperature T_b = c r_k <d>^2 Omega_main / ((1 - f_sl) A) with its error budget:
your calibration error (``--calibration``, relative 1 sigma) and main-beam-outside
power fraction with its relative error (``--sidelobe-fraction``,
``--sidelobe-rel-error``). Prints the budget table, and the T_b line
``T_b = MEDIAN +- SD K`` that a script can read.

    python examples/tb_budget.py POSTERIOR.nc [--calibration 0.005]
        [--sidelobe-fraction 0.01 --sidelobe-rel-error 0.2]
"""

from __future__ import annotations

import argparse

import beaminfer
from beaminfer.products.budget import format_budget


def main() -> None:
    """Budget and print."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("posterior", nargs="+")
    p.add_argument("--calibration", type=float, default=0.005)
    p.add_argument("--sidelobe-fraction", type=float, default=0.01)
    p.add_argument("--sidelobe-rel-error", type=float, default=0.2)
    args = p.parse_args()
    result = beaminfer.tb_budget(
        args.posterior,
        calibration=args.calibration,
        sidelobe_fraction=args.sidelobe_fraction,
        sidelobe_rel_error=args.sidelobe_rel_error,
    )
    print(format_budget(result))
    for target in result["targets"]:
        t = target["t_b_k"]
        print(f"T_b = {t['median']:.3f} +- {t['sd']:.3f} K  ({target['target']})")


if __name__ == "__main__":
    main()
