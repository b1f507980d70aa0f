"""litebird_sim side of bench_vs_litebird_sim.py: pointings of one detector, 72 Hz, 1 rpm.

Run by bench_vs_litebird_sim.py under the interpreter of an environment with
litebird_sim 0.18.0 installed (not a beaminfer dependency). Prints the samples and the
seconds of a first and a second run in the process (imports excluded).
"""

import sys
import time

import litebird_sim as lbs
import numpy as np


def pointings(days: float, delta_time_s: float) -> tuple[int, float, list]:
    t0 = time.perf_counter()
    imo = lbs.Imo(flatfile_location=lbs.PTEP_IMO_LOCATION)  # the bundled IMO, offline
    sim = lbs.Simulation(start_time=0.0, duration_s=days * 86400.0, random_seed=1, imo=imo)
    sim.set_scanning_strategy(
        lbs.SpinningScanningStrategy(
            spin_sun_angle_rad=np.deg2rad(90.0),  # the paper's simple scan, alpha = 90 deg
            precession_rate_hz=0.0,
            spin_rate_hz=1.0 / 60.0,
        ),
        delta_time_s=delta_time_s,
    )
    sim.set_instrument(
        lbs.InstrumentInfo(name="planck30", spin_boresight_angle_rad=np.deg2rad(90.0))
    )
    det = lbs.DetectorInfo(name="lfi27", sampling_rate_hz=72.0)
    (obs,) = sim.create_observations(detectors=[det])
    sim.prepare_pointings()
    pointings, _ = obs.get_pointings("all")
    dt = time.perf_counter() - t0
    return pointings.shape[1], dt, np.rad2deg(pointings[0, :3, 0]).round(3).tolist()


def main(days: float, delta_time_s: float) -> None:
    """Prints: samples, seconds of the first run in this process, seconds of a second run."""
    n, first, head = pointings(days, delta_time_s)
    _, again, _ = pointings(days, delta_time_s)
    print(n, f"{first:.3f}", f"{again:.3f}", head)


if __name__ == "__main__":
    main(float(sys.argv[1]), float(sys.argv[2]))
