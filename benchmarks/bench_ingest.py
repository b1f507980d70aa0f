"""Import speed (issue 19): one day of 19 Hz pointings for one detector (1.64 M samples).

A LiteBIRD-like continuous scan (spin axis 45 deg about the anti-solar direction, 192.348
min; boresight 50 deg, 20 min spin; beaminfer's L2 model) is turned rigidly so that the
detector crosses Jupiter at midday, written in the generic exchange format with UTC times
and a K_CMB signal, and imported: reading, UTC -> TDB, Jupiter in the detector frame for
every sample, the patch, the chunk Jacobians and the TOD files written. The goal is
<= 10 s on 2 cores.

Run: python benchmarks/bench_ingest.py   (the figure goes to docs/ingest.md)
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np

RATE_HZ = 19.0
EPOCH_UTC = "2026-03-01T00:00:00"


def one_day_file(path: Path, days: float = 1.0) -> tuple[Path, int]:
    """Write one day of 19 Hz pointings crossing Jupiter, generic format."""
    from astropy.time import Time, TimeDelta

    from beaminfer.geometry.ephemeris import (
        L2_ORIGIN_BODY,
        Orbit,
        apparent_direction,
        tabulate_body,  # noqa: I001
    )
    from beaminfer.ingest import quaternions as quat
    from beaminfer.ingest.generic import write_generic
    from beaminfer.ingest.synthetic import spin_precession_quaternions

    n = int(days * 86400 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    jd = (Time(EPOCH_UTC, scale="utc") + TimeDelta(t[[0, -1]], format="sec")).tdb.jd
    jd = jd[0] + t / 86400.0  # TDB, to ~1 ms (enough to aim the scan)
    orbit = Orbit(tabulate_body("sun", jd[0], jd[-1]), tabulate_body(L2_ORIGIN_BODY, jd[0], jd[-1]))
    q = spin_precession_quaternions(jd, orbit.antisolar_unit(jd[n // 2]))
    body = tabulate_body("jupiter", jd[0], jd[-1])
    g, _ = apparent_direction(body, orbit, jd[[n // 2]], light_time=True, aberration=True)
    z_mid = quat.axes(q[n // 2])[2]
    axis = np.cross(z_mid, g[0])
    angle = np.arcsin(np.linalg.norm(axis))
    turn = np.concatenate([axis / np.linalg.norm(axis) * np.sin(angle / 2), [np.cos(angle / 2)]])
    q = quat.multiply(turn, q)  # the whole scan turned: the detector meets Jupiter at midday
    rng = np.random.default_rng(0)
    data = {"time": t, "quaternion": q, "signal": rng.normal(0.0, 1e-4, n)}
    attrs = {
        "detector": "bench",
        "time_scale": "UTC",
        "time_epoch": EPOCH_UTC,
        "pointing_frame": "ecliptic",
        "signal_unit": "K_CMB",
        "frequency_ghz": 40.0,
        "noise_sigma": 1e-4,
        "sample_rate_hz": RATE_HZ,
    }
    return write_generic(path, data, attrs, force=True), n


def main() -> None:
    """Time the import and print a line for docs/ingest.md."""
    from beaminfer.ingest.convert import import_tod
    from beaminfer.ingest.generic import read_generic

    with tempfile.TemporaryDirectory() as tmp:
        path, n = one_day_file(Path(tmp) / "day.nc")
        size_mb = path.stat().st_size / 1e6
        times = []
        for k in range(2):
            t0 = time.perf_counter()
            ext = read_generic(path, "bench")
            t1 = time.perf_counter()
            files = import_tod(ext, "jupiter", Path(tmp) / f"out{k}", force=True)
            times.append((t1 - t0, time.perf_counter() - t0))
        import xarray as xr

        kept = sum(xr.open_dataset(f, engine="h5netcdf").sizes["sample"] for f in files)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(
        f"{date.today()} {platform.processor() or platform.machine()}, {cores} cores: "
        f"{n} samples ({size_mb:.0f} MB file), {len(files)} transit file(s), {kept} kept samples; "
        f"import {times[0][1]:.2f} s first (read {times[0][0]:.2f} s), {times[1][1]:.2f} s second"
    )


if __name__ == "__main__":
    main()
