"""A joint fit of two transits: one beam, one r_k per transit, one T_b.

Simulates a scenario in memory (by default the paper's four transits), keeps the
first planet's first two transits, and fits them jointly: MAP with Hessian errors
(``beaminfer.fit``), then NUTS (``beaminfer.sample``) and the planet's T_b combined
over both transits (``beaminfer.tb_budget(..., same_tb=True)``). Prints the MAP beam
beside the single-transit fit of the first transit (the joint sigma error is smaller)
and the combined T_b.

    python examples/joint_fit.py [--scenario S.toml] [--draws 1000 --warmup 500] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

from _common import parser

import beaminfer

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Fit one and two transits, sample the two, combine T_b."""
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(ROOT / "models/paper_elliptical.toml"))
    args = p.parse_args()
    tods = beaminfer.simulate_scenario(args.scenario)
    planet = tods[0].attrs["planet"]
    pair = [ds for ds in tods if ds.attrs["planet"] == planet][:2]
    if len(pair) < 2:
        raise SystemExit(f"the scenario has one {planet} transit only")
    one = beaminfer.fit(pair[0])
    both = beaminfer.fit(pair)
    for label, f in (("single", one), ("joint", both)):
        s = f["params"]["sigma_arcmin"]
        print(
            f"{label:>6}: sigma = {s['value']:.4f} +- {s['error']:.4f} arcmin, "
            f"chi2/DOF = {f['chi2_dof']:.3f}"
        )
    idata = beaminfer.sample(pair, chains=args.chains, draws=args.draws, warmup=args.warmup)
    result = beaminfer.tb_budget(idata, same_tb=True, calibration=0.01, sidelobe_fraction=0.0)
    combined = result["targets"][-1]
    t = combined["t_b_k"]
    print(
        f"T_b = {t['median']:.3f} +- {t['sd']:.3f} K  ({combined['target']}, "
        f"input {pair[0].attrs['t_b_k']:.3f} K)"
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    idata.to_netcdf(str(out / "posterior_joint.nc"), engine="h5netcdf")


if __name__ == "__main__":
    main()
