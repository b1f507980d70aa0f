"""Peak memory of a many-file import (issue 30): 30 days of 32.5 Hz pointings, one file a day.

A LiteBIRD-like continuous scan (spin axis 45 deg about a fixed anti-solar direction,
192.348 min; boresight 50 deg, 20 min spin) is computed for one day; day d is that day
turned about the anti-solar axis by the precession phase d days add (the spin phase repeats:
72 spins a day), and the whole stream is turned rigidly so that the detector crosses
Jupiter in the middle day. It is written as one generic-format file per day
(``day_NN.nc``: UTC times since one epoch, quaternions, a K_CMB signal): 30 x 2.808 M =
84.24 M samples. ``beaminfer import generic DIR/day_*.nc`` then runs in a child process,
which streams the files in time order and keeps the samples within 5 FWHM of the beam
centre; its peak resident set size (the child's own ``VmHWM`` from ``/proc/self/status``,
Linux) and wall time are printed. The goal is < 2 GB.

Run: python benchmarks/bench_import_stream.py [--days 30] [--rate 32.5]
(the figure goes to docs/benchmarks.md; the files need ~135 MB of disk per day)
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

EPOCH_UTC = "2026-03-01T00:00:00"
FWHM_ARCMIN = 30.0
#: The scan's precession period (min), ``spin_precession_quaternions``'s default.
PRECESSION_MIN = 192.348


def _about(axis: np.ndarray, angle: float) -> np.ndarray:
    """The quaternion (scalar last) of a rotation by ``angle`` about the unit ``axis``."""
    return np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])


def write_days(folder: Path, days: int, rate_hz: float) -> int:
    """Write ``days`` one-day files of the scan (module docstring); returns the samples."""
    from astropy.time import Time

    from beaminfer.geometry.ephemeris import L2_ORIGIN_BODY, Orbit, tabulate_body
    from beaminfer.geometry.spacecraft import planet_seen
    from beaminfer.ingest import quaternions as quat
    from beaminfer.ingest.generic import write_generic
    from beaminfer.ingest.synthetic import spin_precession_quaternions

    per_day = int(round(86400 * rate_hz))
    jd0 = Time(EPOCH_UTC, scale="utc").tdb.jd
    sun, emb = tabulate_body("sun", jd0, jd0 + days), tabulate_body(L2_ORIGIN_BODY, jd0, jd0 + days)
    orbit = Orbit(sun, emb)
    mid = days // 2
    antisolar = orbit.antisolar_unit(np.array([jd0 + mid + 0.5]))[0]
    # day 0's scan, once (the costly part); day d is it turned about the anti-solar axis by
    # the precession phase d days add (the spin phase repeats: 72 spins a day)
    q0 = spin_precession_quaternions(jd0 + np.arange(per_day) / rate_hz / 86400.0, antisolar)
    turns = [
        _about(antisolar, 2 * np.pi * (d * 1440.0 / PRECESSION_MIN % 1.0)) for d in range(days)
    ]
    # the whole stream turned rigidly so that the boresight meets Jupiter in the middle day
    jd_mid = np.array([jd0 + mid + 0.5])
    g, _ = planet_seen(tabulate_body("jupiter", jd0, jd0 + days), orbit, jd_mid)
    z_mid = quat.axes(quat.multiply(turns[mid], q0[per_day // 2]))[2]
    axis = np.cross(z_mid, g[0])
    aim = _about(axis / np.linalg.norm(axis), np.arcsin(np.linalg.norm(axis)))
    rng = np.random.default_rng(0)
    attrs = {
        "detector": "bench",
        "time_scale": "UTC",
        "time_epoch": EPOCH_UTC,
        "pointing_frame": "ecliptic",
        "signal_unit": "K_CMB",
        "frequency_ghz": 40.0,
        "noise_sigma": 1e-4,
        "sample_rate_hz": rate_hz,
        "fwhm_arcmin": FWHM_ARCMIN,
    }
    for d in range(days):
        t = np.arange(d * per_day, (d + 1) * per_day) / rate_hz
        q = quat.multiply(quat.multiply(aim, turns[d]), q0)
        data = {"time": t, "quaternion": q, "signal": rng.normal(0.0, 1e-4, per_day)}
        write_generic(folder / f"day_{d:02d}.nc", data, attrs, force=True)
        del q, data
    return days * per_day


#: The child: ``beaminfer import``, then its own peak RSS (VmHWM, kB: the high-water mark
#: since the exec, so the parent's memory is not counted).
CHILD = """
import sys
from beaminfer.cli import main
rc = main(sys.argv[1:])
hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0]
print(hwm.split(':')[1].strip())
sys.exit(rc)
"""


def main() -> None:
    """Write the files, import them in a child process, print a line for docs/benchmarks.md."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=30)
    ap.add_argument("--rate", type=float, default=32.5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "days"
        folder.mkdir()
        t0 = time.perf_counter()
        n = write_days(folder, args.days, args.rate)
        t_write = time.perf_counter() - t0
        size_gb = sum(p.stat().st_size for p in folder.iterdir()) / 1e9
        argv = ["import", "generic", str(folder / "day_*.nc"), "--detector", "bench"]
        argv += ["--out", str(Path(tmp) / "out")]
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-c", CHILD, *argv], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            sys.exit(f"import failed ({r.returncode}): {r.stderr.strip()}")
        peak_mb = float(r.stdout.strip().splitlines()[-1].split()[0]) / 1024.0
        import xarray as xr

        outs = sorted((Path(tmp) / "out").glob("*.nc"))
        kept = 0
        for f in outs:
            with xr.open_dataset(f, engine="h5netcdf") as ds:
                kept += ds.sizes["sample"]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    print(
        f"{now} {platform.machine()}, {cores} cores, load {os.getloadavg()[0]:.1f}: "
        f"{args.days} files, {n} samples at {args.rate:g} Hz ({size_gb:.2f} GB, written in "
        f"{t_write:.0f} s); import {wall:.0f} s wall, peak RSS {peak_mb:.0f} MB; "
        f"{len(outs)} transit file(s), {kept} samples kept (5 FWHM of {FWHM_ARCMIN:g} arcmin)"
    )


if __name__ == "__main__":
    main()
