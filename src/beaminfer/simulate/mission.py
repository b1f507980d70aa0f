"""The mission geometry of a scenario: orbit, body tables, rings and their spin axes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaminfer.config.scenario import ScanLaw, Scenario
from beaminfer.geometry.ephemeris import (
    L2_ORIGIN_BODY,
    BodyTable,
    Orbit,
    apparent_direction,
    tabulate_body,
)
from beaminfer.geometry.scanning import Rings, n_rings, spin_axes


@dataclass(frozen=True)
class MissionGeometry:
    """Everything geometric that a scenario fixes, built once and shared by all transits.

    Attributes
    ----------
    jd_start : float
        TDB Julian date of the mission start (ring 0).
    law : ScanLaw
        The scanning law.
    orbit : Orbit
        The spacecraft's orbit.
    bodies : dict of str to BodyTable
        The planets' tables.
    rings : Rings
        Spin axes and ring bases of every ring of the mission.
    light_time, aberration : bool
        The scenario's switches for the planets' apparent directions.
    """

    jd_start: float
    law: ScanLaw
    orbit: Orbit
    bodies: dict[str, BodyTable]
    rings: Rings
    light_time: bool
    aberration: bool

    def planet_direction(self, planet: str, jd_tdb):
        """Unit direction and distance (km) of ``planet`` from the spacecraft.

        :func:`~beaminfer.geometry.ephemeris.apparent_direction` with the scenario's
        light-time and aberration switches.
        """
        return apparent_direction(
            self.bodies[planet],
            self.orbit,
            jd_tdb,
            light_time=self.light_time,
            aberration=self.aberration,
        )

    @property
    def alpha_rad(self) -> float:
        """Angle between spin axis and boresight (rad)."""
        return float(np.deg2rad(self.law.alpha_deg))


def build_geometry(sc: Scenario, planets=None) -> MissionGeometry:
    """Tabulate the Sun, the Earth-Moon barycentre and the planets over the mission.

    Parameters
    ----------
    sc : Scenario
        The scenario (its mission and scanning tables).
    planets : iterable of str, optional
        Planets to tabulate; default the scenario's targets.

    Returns
    -------
    MissionGeometry
    """
    from astropy.time import Time

    m = sc.mission
    jd0 = Time(m.start, scale="tdb").jd
    jd1 = jd0 + m.duration_days
    sun = tabulate_body("sun", jd0, jd1, m.ephemeris)
    emb = tabulate_body(L2_ORIGIN_BODY, jd0, jd1, m.ephemeris)
    orbit = Orbit(
        sun,
        emb,
        l2_distance_km=m.l2_distance_km,
        amplitude_y_km=m.lissajous_amplitude_y_km,
        amplitude_z_km=m.lissajous_amplitude_z_km,
        period_days=m.lissajous_period_days,
        jd_ref=jd0,
    )
    names = planets if planets is not None else sc.targets.planets
    bodies = {name: tabulate_body(name, jd0, jd1, m.ephemeris) for name in names}
    law = sc.scanning.law()
    rings = spin_axes(law, orbit, jd0, np.arange(n_rings(law, m.duration_days)))
    return MissionGeometry(jd0, law, orbit, bodies, rings, m.light_time, m.aberration)
