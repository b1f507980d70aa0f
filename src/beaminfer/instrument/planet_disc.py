"""The area of a planet's disc, as the simulator and the temperature budget use it.

Three conventions (``targets.disc``):

- ``"projected"``: the oblate spheroid as seen from the spacecraft, an ellipse of
  semi-axes R_eq and R_pol' = sqrt(R_eq^2 sin^2 B + R_pol^2 cos^2 B), B the
  sub-spacecraft latitude (:func:`beaminfer.geometry.planets.sub_observer_latitude_rad`);
  area pi R_eq R_pol'.
- ``"oblate"``: pi R_eq R_pol, the spheroid seen from its equatorial plane (B = 0).
- ``"paper"``: pi R_eq^2, the paper's Eq. 2.
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.constants import planet

__all__ = ["DISCS", "disc_area_km2", "projected_polar_radius_km", "spheroid_area_km2"]

#: The disc conventions.
DISCS = ("projected", "oblate", "paper")


def projected_polar_radius_km(radius_eq_km, radius_pol_km, sub_latitude_rad):
    """Semi-minor axis of an oblate spheroid's outline seen from latitude B.

    Parameters
    ----------
    radius_eq_km, radius_pol_km : float or array_like
        Equatorial and polar radii.
    sub_latitude_rad : float or array_like
        The observer's planetocentric latitude B.

    Returns
    -------
    numpy.ndarray or float
        sqrt(R_eq^2 sin^2 B + R_pol^2 cos^2 B).
    """
    s, c = np.sin(sub_latitude_rad), np.cos(sub_latitude_rad)
    return np.sqrt((radius_eq_km * s) ** 2 + (radius_pol_km * c) ** 2)


def spheroid_area_km2(disc: str, radius_eq_km, radius_pol_km, sub_latitude_rad=None):
    """Disc area of a spheroid of given radii under a convention (arrays broadcast).

    Parameters
    ----------
    disc : {"projected", "oblate", "paper"}
        The convention (module docstring).
    radius_eq_km, radius_pol_km : float or array_like
        The radii.
    sub_latitude_rad : float or array_like, optional
        B; required for ``"projected"``.

    Returns
    -------
    numpy.ndarray or float
        The area (km^2).
    """
    if disc == "paper":
        return math.pi * np.asarray(radius_eq_km) ** 2
    if disc == "oblate":
        return math.pi * np.asarray(radius_eq_km) * radius_pol_km
    if disc == "projected":
        if sub_latitude_rad is None:
            raise ValueError("the projected disc needs the sub-spacecraft latitude B")
        return (
            math.pi
            * np.asarray(radius_eq_km)
            * projected_polar_radius_km(radius_eq_km, radius_pol_km, sub_latitude_rad)
        )
    raise ValueError(f"disc must be one of {DISCS}, got {disc!r}")


def disc_area_km2(planet_name: str, disc: str, sub_latitude_rad: float | None = None) -> float:
    """Area of a planet's disc (IAU radii).

    Parameters
    ----------
    planet_name : str
        A planet of `beaminfer.constants.PLANETS` (case-insensitive).
    disc : {"projected", "oblate", "paper"}
        ``"projected"``: pi R_eq R_pol'(B); ``"oblate"``: pi R_eq R_pol; ``"paper"``:
        pi R_eq^2 (the paper's Eq. 2).
    sub_latitude_rad : float, optional
        The sub-spacecraft latitude B (rad), required for ``"projected"``.

    Returns
    -------
    float
        The area (km^2).
    """
    p = planet(planet_name)
    return float(spheroid_area_km2(disc, p.radius_eq_km, p.radius_pol_km, sub_latitude_rad))
