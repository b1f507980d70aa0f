"""The celestial frames an external TOD may state, and their rotation to the ecliptic."""

from __future__ import annotations

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.geometry.ephemeris import icrs_to_ecliptic_matrix
from beaminfer.ingest import quaternions as quat

#: "ecliptic": the J2000 barycentric mean ecliptic (beaminfer's frame, litebird_sim's);
#: "icrs": the ICRS (equatorial).
FRAMES = ("ecliptic", "icrs")


def check_frame(frame, where: str) -> str:
    """The stated frame, lower case; raises BeamInferError when missing or unknown."""
    if frame is None or str(frame).strip() == "":
        raise BeamInferError(
            f"{where}: the pointing frame is not stated (attribute 'pointing_frame': "
            f"{' or '.join(FRAMES)})"
        )
    name = str(frame).lower()
    if name not in FRAMES:
        raise BeamInferError(f"{where}: pointing frame {frame!r} is not one of {', '.join(FRAMES)}")
    return name


def to_ecliptic_quat(q: np.ndarray, frame: str) -> np.ndarray:
    """Detector-to-ecliptic quaternions from detector-to-``frame`` ones."""
    if frame == "ecliptic":
        return q
    return quat.multiply(quat.from_matrix(icrs_to_ecliptic_matrix()), q)


def to_ecliptic_vectors(v: np.ndarray, frame: str) -> np.ndarray:
    """Vectors (..., 3) given in ``frame``, in the ecliptic."""
    if frame == "ecliptic":
        return v
    return v @ icrs_to_ecliptic_matrix().T
