"""The odd-m terms of an off-axis beam on the sphere, which the closed form leaves out.

The exported b_lm of an elliptical Gaussian are the small-angle closed form
(:func:`beaminfer.beams.harmonics.elliptical_gaussian_blm`, Planck LevelS's): zero at odd
m. The exact transform of the direction-cosine beam put at the pole
(:func:`beaminfer.beams.harmonics.gaussian_blm`: the beam at its off-axis position
``x0, y0``, projected onto the sphere about its centre) has small odd-m terms. This
script prints, for the paper's Table 2 elliptical beam
(:data:`beaminfer.studies.cmb.study.TABLE2_ELLIPTICAL`) and on axis, the largest |b_lm|
of each m over l as a fraction of the largest |b_lm| overall.

Run: python benchmarks/bench_blm_odd_m.py [--lmax 1200] [--mmax 6]
(figures in docs/pipelines.md, "Harmonics").
"""

from __future__ import annotations

import argparse
import json
import time

import healpy as hp
import numpy as np

from beaminfer.beams.harmonics import gaussian_blm
from beaminfer.studies.cmb.study import TABLE2_ELLIPTICAL


def per_m_fraction(blm: np.ndarray, lmax: int, mmax: int) -> list[float]:
    """max_l |b_lm| / max |b_lm| for m = 0..mmax."""
    top = float(np.max(np.abs(blm)))
    out = []
    for m in range(mmax + 1):
        idx = [hp.Alm.getidx(lmax, ell, m) for ell in range(m, lmax + 1)]
        out.append(float(np.max(np.abs(blm[idx]))) / top)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lmax", type=int, default=1200)
    ap.add_argument("--mmax", type=int, default=6)
    args = ap.parse_args()
    t2 = TABLE2_ELLIPTICAL
    shape = {k: t2[k] for k in ("r", "eps_deg")}
    record = {"date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "beam": t2}
    for label, x0, y0 in (("off axis (Table 2)", t2["x0"], t2["y0"]), ("on axis", 0.0, 0.0)):
        blm = gaussian_blm(
            t2["sigma_arcmin"], args.lmax, args.mmax, x0=x0, y0=y0, nthreads=1, **shape
        )
        fractions = per_m_fraction(blm, args.lmax, args.mmax)
        record[label] = {f"m={m}": f"{v:.2e}" for m, v in enumerate(fractions)}
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
