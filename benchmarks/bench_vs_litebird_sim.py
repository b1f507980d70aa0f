"""beaminfer vs litebird_sim 0.18.0, side by side in one run (issue 2's speed targets).

1. One Jupiter transit, every spin circle sampled (72 Hz at 1 rpm): beaminfer's simulation
   (geometry, transit finder, pointing, beam, signal, noise) in memory, and again with its
   netCDF file, against litebird_sim generating the pointings of the same time span in memory
   (interpolation step 1 s).
2. Pointing throughput for a full day of continuous 72 Hz samples: beaminfer's telescope
   frames (x_T, y_T, z_T for every sample) against litebird_sim's pointings.

litebird_sim is not a beaminfer dependency: install it in its own environment and give its
interpreter, e.g. ``python3 -m venv /tmp/lbs && /tmp/lbs/bin/pip install litebird_sim==0.18.0``
then ``LBS_PYTHON=/tmp/lbs/bin/python python benchmarks/bench_vs_litebird_sim.py``.
"""

from __future__ import annotations

import math
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def litebird(days: float) -> tuple[int, float, float]:
    """(pointings, seconds of a first run, seconds of a second run in the same process)."""
    py = os.environ.get("LBS_PYTHON")
    if not py:
        raise SystemExit("set LBS_PYTHON to an interpreter with litebird_sim 0.18.0")
    out = subprocess.run(
        [py, str(ROOT / "benchmarks" / "lbs_pointings.py"), str(days), "1"],
        capture_output=True,
        text=True,
        check=True,
    )
    n, first, again = out.stdout.split()[:3]
    return int(n), float(first), float(again)


def beaminfer_transit() -> dict:
    """Samples, span and seconds of Jupiter I, every circle: in memory (first and second run
    in this process) and with the netCDF file.

    In memory: the mission geometry (ephemeris tables, spin axes), the transit finder and
    the transit's TOD Dataset (pointing, beam, signal, noise), as litebird_sim's side
    computes its pointings in memory. Imports are excluded on both sides, including the
    modules that xarray and astropy import lazily on first use.
    """
    import math

    import astropy.coordinates  # noqa: F401
    import xarray as xr

    from beaminfer.config.scenario import load, with_overrides
    from beaminfer.formats.tod import write_tod
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import simulate_transit
    from beaminfer.simulate.transits import find_transits

    xr.Dataset({"a": ("n", np.zeros(3))})  # xarray's lazy imports (dask.array, ...)
    sc = with_overrides(
        load(ROOT / "models/paper_jupiter1_elliptical.toml"), scanning={"sampling": "circle"}
    )

    def in_memory():
        geom = build_geometry(sc)
        h = math.radians(sc.scanning.patch_half_width_deg)
        rings = find_transits(geom, "jupiter", sc.beam.x_star, h)[0]
        return simulate_transit(sc, geom, "jupiter", 1, rings, sc.seed)

    out = {}
    t = time.perf_counter()
    ds = in_memory()
    out["first_s"] = time.perf_counter() - t
    out["n"], out["span_s"] = ds.sizes["sample"], float(ds.time_s.max() - ds.time_s.min())
    del ds
    t = time.perf_counter()
    ds = in_memory()
    out["again_s"] = time.perf_counter() - t
    del ds
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        write_tod(in_memory(), Path(d) / "jupiter_1.nc")
        out["file_s"] = time.perf_counter() - t
    return out


def beaminfer_day_pointings() -> tuple[int, float]:
    from beaminfer.config.scenario import load
    from beaminfer.geometry.frames import telescope_frame
    from beaminfer.simulate.mission import build_geometry

    sc = load(ROOT / "models/paper_jupiter1_elliptical.toml")
    geom = build_geometry(sc)  # not timed: tabulating ephemerides once per mission
    rate, spin_s = 72.0, 60.0
    t = time.perf_counter()
    n = 0
    per_ring = int(sc.scanning.pointing_period_h * 3600 * rate)
    for k in range(int(24 / sc.scanning.pointing_period_h)):
        phi = (np.arange(per_ring) / rate) * (2 * math.pi / spin_s)
        x, y, z = telescope_frame(
            geom.rings.s[k], geom.rings.e1[k], geom.rings.e2[k], geom.alpha_rad, phi
        )
        n += z.shape[0]
    return n, time.perf_counter() - t


def main() -> None:
    from beaminfer.runtime import configure

    configure()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}  (2-core machine; ratios, not absolutes)")
    b = beaminfer_transit()
    days = b["span_s"] / 86400.0
    n_l, first_l, again_l = litebird(days)
    print(
        f"transit, every circle, {days:.2f} d: beaminfer {b['n']} in-patch samples with "
        f"signal and noise, in memory {b['first_s']:.2f} s (again {b['again_s']:.2f} s), with "
        f"the netCDF file {b['file_s']:.2f} s; litebird_sim {n_l} pointings {first_l:.2f} s "
        f"(again {again_l:.2f} s); ratios: first runs {first_l / b['first_s']:.1f}x, second "
        f"runs {again_l / b['again_s']:.1f}x, with the file {first_l / b['file_s']:.1f}x"
    )
    n_bd, t_bd = beaminfer_day_pointings()
    n_ld, t_ld, _ = litebird(1.0)
    print(
        f"one day of 72 Hz pointings: beaminfer {n_bd / t_bd / 1e6:.2f} M samples/s, "
        f"litebird_sim {n_ld / t_ld / 1e6:.2f} M samples/s (setup included); "
        f"ratio {n_bd / t_bd / (n_ld / t_ld):.2f}"
    )


if __name__ == "__main__":
    main()
