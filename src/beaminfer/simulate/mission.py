"""The mission geometry of a scenario: orbit, body tables, rings and their spin axes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.config.scenario import ScanLaw, Scenario
from beaminfer.constants import PLANETS
from beaminfer.errors import EphemerisError
from beaminfer.formats.ephemeris_tables import read_observer_table, read_state_table
from beaminfer.geometry.ephemeris import (
    BodyTable,
    Orbit,
    tabulate_body,
)
from beaminfer.geometry.scanning import Rings, n_rings, spin_axes
from beaminfer.geometry.spacecraft import (
    ObservedPlanet,
    OrbitChoice,
    TabulatedOrbit,
    make_orbit,
    observed_planet,
    planet_seen,
)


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
    observed: dict[str, ObservedPlanet] = field(default_factory=dict)

    def planet_direction(self, planet: str, jd_tdb):
        """Unit direction and distance (km) of ``planet`` from the spacecraft.

        :func:`~beaminfer.geometry.ephemeris.apparent_direction` with the scenario's
        light-time and aberration switches; for a planet of ``observed`` (an observer
        table, ``mission.planet_table``) the table's direction, aberrated by the
        spacecraft's velocity when ``aberration``.
        """
        body = self.observed.get(planet) or self.bodies[planet]
        return planet_seen(
            body, self.orbit, jd_tdb, light_time=self.light_time, aberration=self.aberration
        )

    def ephemeris_attrs(self) -> dict:
        """Where the spacecraft and the planets come from, as TOD attributes."""
        orbit = self.orbit
        out = {"spacecraft_orbit": "l2 model"}
        if isinstance(orbit, TabulatedOrbit):
            out = {
                "spacecraft_orbit": "ephemeris file",
                "spacecraft_ephemeris": Path(orbit.source).name,
                "spacecraft_ephemeris_sha256": orbit.sha256,
            }
        for name, obs in self.observed.items():
            out[f"planet_table_{name}"] = Path(obs.source).name
            out[f"planet_table_{name}_sha256"] = obs.sha256
        return out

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
    orbit = make_orbit(orbit_choice(sc), jd0, jd1, m.ephemeris, sun=sun)
    if m.spacecraft_ephemeris:
        orbit.require_span(jd0, jd1 + 1.0 / 24.0, "the mission (mission.start, duration_days)")
    observed = {}
    if m.planet_table:
        obs = planet_observer_table(m.planet_table)
        observed[obs.name] = obs
    names = planets if planets is not None else sc.targets.planets
    bodies = {name: tabulate_body(name, jd0, jd1, m.ephemeris) for name in names}
    law = sc.scanning.law()
    rings = spin_axes(law, orbit, jd0, np.arange(n_rings(law, m.duration_days)))
    for name, obs in observed.items():
        if name in names and (obs.jd_tdb[0] > jd0 or obs.jd_tdb[-1] < jd1):
            raise EphemerisError(
                f"{obs.source}: the {name} observer table does not cover the mission "
                f"(JD {jd0:.3f} to {jd1:.3f} TDB)"
            )
    return MissionGeometry(jd0, law, orbit, bodies, rings, m.light_time, m.aberration, observed)


def orbit_choice(sc: Scenario) -> OrbitChoice:
    """The scenario's spacecraft: ``mission.spacecraft_ephemeris`` (a state table) when
    given, else the L2 model on the ``mission.lissajous_*`` orbit."""
    m = sc.mission
    table = read_state_table(m.spacecraft_ephemeris) if m.spacecraft_ephemeris else None
    return OrbitChoice(
        table=table,
        l2_distance_km=m.l2_distance_km,
        amplitude_y_km=m.lissajous_amplitude_y_km,
        amplitude_z_km=m.lissajous_amplitude_z_km,
        period_days=m.lissajous_period_days,
    )


def planet_observer_table(path) -> ObservedPlanet:
    """A planet's direction from a Horizons OBSERVER table (``mission.planet_table``)."""
    obs = observed_planet(read_observer_table(path))
    if obs.name not in PLANETS:
        raise EphemerisError(
            f"{path}: target {obs.name!r} is not a planet beaminfer simulates "
            f"({', '.join(PLANETS)})"
        )
    return obs
