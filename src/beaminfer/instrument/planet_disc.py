"""The area of a planet's disc, as the simulator and the temperature budget use it."""

from __future__ import annotations

import math

from beaminfer.constants import planet

__all__ = ["disc_area_km2"]


def disc_area_km2(planet_name: str, disc: str) -> float:
    """Area of a planet's disc seen face-on.

    Parameters
    ----------
    planet_name : str
        A planet of `beaminfer.constants.PLANETS` (case-insensitive).
    disc : {"oblate", "paper"}
        ``"oblate"``: pi R_eq R_pol; otherwise pi R_eq^2 (the paper's Eq. 2).

    Returns
    -------
    float
        The area (km^2).
    """
    p = planet(planet_name)
    return math.pi * p.radius_eq_km * (p.radius_pol_km if disc == "oblate" else p.radius_eq_km)
