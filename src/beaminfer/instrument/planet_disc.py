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

from beaminfer.constants import SATURN_RINGS, planet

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


def saturn_ring_areas_km2(sub_latitude_rad: float, radius_eq_km=None, radius_pol_km=None, n=20001):
    """The disc area Saturn's rings hide and their own effective emitting area (km^2).

    The rings lie in the equatorial plane; seen from latitude B a ring of radius r
    projects to an ellipse of semi-axes r and r |sin B|. Of each ring annulus (radii
    r_1..r_2, normal optical depth tau, opacity eps = 1 - exp(-tau / |sin B|)) the near
    half lies in front of the disc and the far half behind it; by symmetry both overlap
    the disc's ellipse (R_eq, R_pol'(B)) by the same area O. Then

        hidden = eps O         (disc area the near half covers),
        ring   = eps (A_ann - O),  A_ann = pi (r_2^2 - r_1^2) |sin B|

    (the annulus less its far half behind the planet). The planet is a point source to
    the beam (the A ring's outer edge, 137 000 km, subtends 0.36' at 9 AU), so only these
    areas enter the signal: T_b (A - hidden) + T_ring ring. Light scattered between the
    rings and the shadow of the planet on the rings are neglected (docs/planets.md).

    Parameters
    ----------
    sub_latitude_rad : float
        The ring opening angle B (the sub-spacecraft latitude).
    radius_eq_km, radius_pol_km : float, optional
        Saturn's radii (default the IAU values).
    n : int
        Quadrature points across the disc (midpoint rule in y).

    Returns
    -------
    tuple of float
        (hidden, ring) in km^2; (0, 0) at B = 0 (rings edge on).
    """
    p = planet("saturn")
    r_eq = p.radius_eq_km if radius_eq_km is None else float(radius_eq_km)
    r_pol = p.radius_pol_km if radius_pol_km is None else float(radius_pol_km)
    s = abs(math.sin(sub_latitude_rad))
    if s < 1e-9:
        return 0.0, 0.0
    r_proj = float(projected_polar_radius_km(r_eq, r_pol, sub_latitude_rad))
    y = (np.arange(n) + 0.5) * (r_proj / n)  # y >= 0: one half of the disc
    half_disc = r_eq * np.sqrt(np.clip(1.0 - (y / r_proj) ** 2, 0.0, None))
    hidden = ring = 0.0
    for rg in SATURN_RINGS:
        eps = 1.0 - math.exp(-rg.tau / s)
        lo = np.sqrt(np.clip(rg.inner_km**2 - (y / s) ** 2, 0.0, None))
        hi = np.sqrt(np.clip(rg.outer_km**2 - (y / s) ** 2, 0.0, None))
        # |x| in [lo, hi] (the annulus) and |x| <= half_disc, both signs of x
        overlap = 2.0 * np.sum(np.clip(np.minimum(hi, half_disc) - lo, 0.0, None)) * (r_proj / n)
        annulus = math.pi * (rg.outer_km**2 - rg.inner_km**2) * s
        hidden += eps * overlap
        ring += eps * (annulus - overlap)
    return float(hidden), float(ring)
