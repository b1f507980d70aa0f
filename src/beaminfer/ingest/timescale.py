"""Sample times of external TOD: seconds since an epoch in TDB, TT, TAI or UTC, to TDB."""

from __future__ import annotations

import numpy as np

from beaminfer.constants import SECONDS_PER_DAY
from beaminfer.errors import BeamInferError

#: Accepted time scales (astropy's names, upper case in the files).
TIME_SCALES = ("TDB", "TT", "TAI", "UTC")
#: Spacing (s) of the scale-difference table's knots, at whole multiples of it since the
#: epoch, so that a file split in pieces gets the same times as the whole (its error,
#: from TDB - TT's daily term, is below a nanosecond).
KNOT_STEP_S = 600.0


def epoch_jd_tdb(epoch, scale: str, where: str) -> float:
    """TDB Julian date of an epoch given as an ISO string or MJD float in ``scale``."""
    from astropy.time import Time

    scale = check_scale(scale, where)
    try:
        if isinstance(epoch, (int, float, np.floating, np.integer)):
            t = Time(float(epoch), format="mjd", scale=scale.lower())
        else:
            t = Time(str(epoch), scale=scale.lower())
    except ValueError as exc:
        raise BeamInferError(f"{where}: time epoch {epoch!r} is not a date ({exc})") from None
    return float(t.tdb.jd)


def check_scale(scale, where: str) -> str:
    """The time scale, upper case; raises BeamInferError when missing or unknown."""
    name = str(scale or "").upper()
    if name not in TIME_SCALES:
        raise BeamInferError(
            f"{where}: time scale {scale!r} is not stated or not one of {', '.join(TIME_SCALES)}"
        )
    return name


def to_jd_tdb(epoch, scale: str, seconds, where: str) -> tuple[np.ndarray, float]:
    """TDB Julian dates of samples ``seconds`` (SI seconds) after ``epoch`` in ``scale``.

    The seconds elapse uniformly (SI), so TDB = epoch_TDB + t + the periodic TDB - TT
    term's change since the epoch (at most 1.7 ms), tabulated every :data:`KNOT_STEP_S`
    since the epoch and interpolated; the scale then only fixes the epoch.

    Returns
    -------
    jd_tdb : numpy.ndarray
        The samples' TDB Julian dates.
    jd_epoch_tdb : float
        The epoch's TDB Julian date.
    """
    from astropy.time import Time, TimeDelta

    scale = check_scale(scale, where)
    t = np.asarray(seconds, dtype=float)
    jd0 = epoch_jd_tdb(epoch, scale, where)
    jd = jd0 + t / SECONDS_PER_DAY
    if scale == "TDB" or t.size == 0:
        return jd, jd0
    k0, k1 = np.floor(t.min() / KNOT_STEP_S), np.ceil(t.max() / KNOT_STEP_S)
    grid = KNOT_STEP_S * np.arange(k0, max(k1, k0 + 1.0) + 1.0)
    start = Time(str(epoch), scale=scale.lower()) if isinstance(epoch, str) else None
    if start is None:
        start = Time(float(epoch), format="mjd", scale=scale.lower())
    tdb = (start + TimeDelta(grid, format="sec")).tdb
    delta_s = ((tdb.jd1 - np.floor(jd0)) + tdb.jd2 - (jd0 - np.floor(jd0))) * SECONDS_PER_DAY - grid
    return jd + np.interp(t, grid, delta_s) / SECONDS_PER_DAY, jd0
