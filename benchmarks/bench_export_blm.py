"""Export speed: b_lm of the posterior-mean beam and of 100 draws to lmax 3000, written.

Issue 31's target: at most 30 s on 2 cores. On a synthetic 4000-draw posterior of the
paper's Jupiter I elliptical beam (sigma 14.01', r 1.3, at the design centre, so the
projection to the sky is included), times (a) reading the draws and projecting them to
the sky, (b) the mean b_lm over 1000 of the 4000 draws (export's default, evenly
thinned; ``--mean-draws 0``: all), (c) the b_lm of 100 draws, (d) writing
``blm_mean.fits`` and ``blm_draws.fits``, and (e) ``export_products`` end to end (also the
HEALPix and GRASP maps and the record). Wall and process CPU seconds; mmax is the beam's
need (every |b_lm| beyond below 1e-6 of the largest |b_l0|).

``--model hermite4``: the same Gaussian part with a Gauss-Hermite series (coefficients
drawn once from their prior, a 1 % posterior spread about them): the flat-sky J_m
transform about each draw's centroid.

Run: python benchmarks/bench_export_blm.py [--lmax 3000] [--draws 100] [--model hermite4]
(figures go to docs/benchmarks.md; pin to 2 cores with ``taskset -c 0,1`` where the
machine has more)
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np


def synthetic_posterior(
    path: Path, n_chains: int = 4, n_draws: int = 1000, model: str = "elliptical"
) -> Path:
    """A posterior file of Jupiter-I-like beam draws (no embedded scenario)."""
    import arviz as az

    from beaminfer.beams import registry, shapelets
    from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN
    from beaminfer.formats.posterior import write_posterior

    rng = np.random.default_rng(0)
    shape = (n_chains, n_draws)
    post = {
        "sigma_arcmin": 14.01381 * np.exp(0.001 * rng.standard_normal(shape)),
        "r": 1.3 * np.exp(0.003 * rng.standard_normal(shape)),
        "eps_deg": 0.5 * rng.standard_normal(shape),
        "x_star": DESIGN_X_STAR + 0.05 * RAD_PER_ARCMIN * rng.standard_normal(shape),
        "y_star": DESIGN_Y_STAR + 0.05 * RAD_PER_ARCMIN * rng.standard_normal(shape),
    }
    if model != "elliptical":
        for k in shapelets.coefficient_names(registry.order_of(model)):
            a = rng.normal(0.0, shapelets.prior_sd(k))
            post[k] = a + 0.01 * abs(a) * rng.standard_normal(shape)
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(model=model)
    return write_posterior(idata, path)


#: export's default (beaminfer.products.export.compute.MEAN_DRAWS).
MEAN_DRAWS_DEFAULT = 1000


def _timed(label, fn, rows):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    rows.append((label, time.perf_counter() - t, time.process_time() - c))
    return out


def main() -> None:
    """Run the benchmark and print a markdown table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lmax", type=int, default=3000)
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--mean-draws", type=int, default=MEAN_DRAWS_DEFAULT)
    ap.add_argument("--model", default="elliptical", help="elliptical or hermite<n>")
    args = ap.parse_args()
    if args.mean_draws <= 0:
        args.mean_draws = None  # all

    from beaminfer.formats.beam_files import write_alm_fits
    from beaminfer.products.export.compute import (
        choose_mmax,
        draw_blms,
        mean_blm,
        mean_index,
        sky_beams,
    )
    from beaminfer.products.export.products import export_products
    from beaminfer.products.window.read import read_window_draws

    rows: list = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = synthetic_posterior(tmp / f"posterior_{args.model}.nc", model=args.model)
        t0 = time.perf_counter()
        draws = _timed("read 4000 draws, project to the sky", lambda: sky_beams(
            read_window_draws([str(path)])), rows)  # fmt: skip
        mmax = _timed("choose mmax", lambda: choose_mmax(draws, args.lmax), rows)
        used = mean_index(draws.n, args.mean_draws)
        blm, _ = _timed(f"mean b_lm, {used.size} of {draws.n} draws, lmax {args.lmax}, mmax {mmax}",
                        lambda: mean_blm(draws, args.lmax, mmax, used), rows)  # fmt: skip
        idx = np.arange(args.draws)
        blms = _timed(f"b_lm of {args.draws} draws",
                      lambda: draw_blms(draws, idx, args.lmax, mmax), rows)  # fmt: skip
        _timed("write blm_mean.fits + blm_draws.fits", lambda: (
            write_alm_fits(tmp / "m.fits", [blm], args.lmax, mmax),
            write_alm_fits(tmp / "d.fits", list(blms), args.lmax, mmax),
        ), rows)  # fmt: skip
        core = time.perf_counter() - t0
        size = (tmp / "d.fits").stat().st_size / 1e6
        paths = _timed(
            "export_products end to end (+ maps, GRASP, record)",
            lambda: export_products(
                tmp / "e",
                posteriors=[path],
                lmax=args.lmax,
                n_draws=args.draws,
                mean_draws=args.mean_draws,
            ),
            rows,
        )
        total = sum(p.stat().st_size for p in paths) / 1e6
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    print(f"model {args.model}; {now}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f}")  # fmt: skip
    print("\n| step | wall s | CPU s |\n| --- | --- | --- |")
    for label, wall, cpu in rows:
        print(f"| {label} | {wall:.2f} | {cpu:.2f} |")
    print(
        f"\nb_lm of the mean and {args.draws} draws, written: {core:.2f} s wall (target 30 s); "
        f"blm_draws.fits {size:.1f} MB; the five export files {total:.1f} MB"
    )


if __name__ == "__main__":
    main()
