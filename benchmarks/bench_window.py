"""Window-function speed: B_l of 4000 posterior draws to lmax 1000 (issue 17: <= 30 s on 2 cores).

Times (a) the closed-form windows of 4000 elliptical-Gaussian draws, (b) their bands,
fractional error and eigenmodes, (c) ``window_products`` end to end on a synthetic
4000-draw posterior file (reading, computing, writing the FITS, CSVs, PNG and JSON),
and for Gauss-Hermite posteriors (``--hermite 4 6 8``, default all three) (d) the
transform of 4000 draws (:func:`beaminfer.products.window.hermite.hermite_windows`) and
(e) ``window_products`` end to end on a synthetic 4000-draw ``hermite<n>`` posterior.

Run: python benchmarks/bench_window.py [--hermite 4 6 8]
(figures go to docs/window.md and docs/benchmarks.md; pin to 2 cores with
``taskset -c 0,1`` where the machine has more)
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np


def synthetic_posterior(path: Path, n_chains: int = 4, n_draws: int = 1000, order: int = 0) -> Path:
    """A posterior file of Jupiter-I-like beam draws (no embedded scenario).

    ``order`` > 0 adds Gauss-Hermite coefficients a_ij ~ N(prior sd / 2, 0.001) of a
    ``hermite<order>`` model.
    """
    import arviz as az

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
    if order:
        from beaminfer.beams import shapelets

        for k in shapelets.coefficient_names(order):
            post[k] = 0.5 * shapelets.prior_sd(k) + 0.001 * rng.standard_normal(shape)
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs["model"] = f"hermite{order}" if order else "elliptical"
    return write_posterior(idata, path)


def main(argv=None) -> None:
    """Time the steps and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hermite", type=int, nargs="*", default=[4, 6, 8])
    args = ap.parse_args(argv)
    from beaminfer.runtime import configure

    configure(compile_cache=False)
    from beaminfer.products.window.compute import gaussian_window, sky_sigmas, window_stats
    from beaminfer.products.window.products import window_products

    n, lmax = 4000, 1000
    rng = np.random.default_rng(1)
    sig = 14.01381 * np.exp(0.001 * rng.standard_normal(n))
    r = 1.3 * np.exp(0.003 * rng.standard_normal(n))
    t = time.perf_counter()
    sp, sm = sky_sigmas(sig, r, 0.0, -5.76035e-2, 7.91971e-2)
    bl = gaussian_window(sp, sm, lmax)
    t_bl = time.perf_counter() - t
    t = time.perf_counter()
    window_stats(bl, 5)
    t_stats = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as d:
        post = synthetic_posterior(Path(d) / "posterior.nc")
        t = time.perf_counter()
        window_products(
            [post], Path(d) / "w", lmax=lmax, sidelobe_fraction=0.02, sidelobe_rel_error=0.3
        )
        t_all = time.perf_counter() - t
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(
        f"machine: {platform.processor() or platform.machine()}, {cores} cores usable "
        f"({os.cpu_count()} present), load average {os.getloadavg()[0]:.1f}, {date.today()}"
    )
    print(f"B_l of {n} draws to lmax {lmax} (closed form): {t_bl:6.2f} s")
    print(f"bands, fractional error, 5 eigenmodes:        {t_stats:6.2f} s")
    print(f"window_products end to end (read+compute+write): {t_all:6.2f} s")
    for order in args.hermite:
        t_h, t_hall = _bench_hermite(order, n, lmax)
        print(f"hermite{order}: B_l of {n} draws to lmax {lmax} (transform): {t_h:6.2f} s")
        print(f"hermite{order}: window_products end to end:             {t_hall:6.2f} s")


def _bench_hermite(order: int, n: int, lmax: int) -> tuple[float, float]:
    from beaminfer.beams import shapelets
    from beaminfer.products.window.hermite import hermite_windows
    from beaminfer.products.window.products import window_products

    rng = np.random.default_rng(order)
    sig = 14.01381 * np.exp(0.001 * rng.standard_normal(n))
    g1 = 0.26 + 0.002 * rng.standard_normal(n)
    g2 = 0.1 + 0.002 * rng.standard_normal(n)
    cf = {
        k: 0.5 * shapelets.prior_sd(k) + 0.001 * rng.standard_normal(n)
        for k in shapelets.coefficient_names(order)
    }
    t = time.perf_counter()
    hermite_windows(sig, g1, g2, cf, order, lmax, x_star=-5.76035e-2, y_star=7.91971e-2)
    t_h = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as d:
        post = synthetic_posterior(Path(d) / "posterior.nc", order=order)
        t = time.perf_counter()
        window_products(
            [post], Path(d) / "w", lmax=lmax, sidelobe_fraction=0.02, sidelobe_rel_error=0.3
        )
        t_hall = time.perf_counter() - t
    return t_h, t_hall


if __name__ == "__main__":
    main()
