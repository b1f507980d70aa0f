"""Simulate every transit a scenario asks for and write one TOD file per transit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from beaminfer import __version__
from beaminfer.beams.scenario import scenario_beam
from beaminfer.config.scenario import Scenario
from beaminfer.constants import PLANETS, SATURN_RING_TB_K
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_group, refuse_existing
from beaminfer.formats.provenance import SCENARIO_ATTR
from beaminfer.formats.tod import make_dataset, write_tod
from beaminfer.geometry.planets import sub_observer_latitude_rad
from beaminfer.instrument.noise import (
    default_f_min_hz,
    one_over_f_noise,
    ring_averaged_one_over_f,
    white_sigma_from_net,
)
from beaminfer.instrument.planet_disc import disc_area_km2, saturn_ring_areas_km2
from beaminfer.instrument.realistic import grid_beam_attrs
from beaminfer.instrument.solid_angle import main_beam_solid_angle_sr
from beaminfer.simulate.mission import MissionGeometry, build_geometry
from beaminfer.simulate.transits import (
    check_coverage,
    find_transits,
    omega_4pi_sr,
    phase_step_rad,
    planet_signal_mk,
    sample_transit,
)

PLANET_ORDER = {name: i for i, name in enumerate(PLANETS)}
ROMAN = {1: "I", 2: "II", 3: "III", 4: "IV", 5: "V", 6: "VI"}


def noise_sigma_mk(sc: Scenario, sample_rate_hz: float, circles_per_ring: int) -> float:
    """White-noise rms per output sample."""
    n = sc.noise
    if n.net_uk_sqrt_s > 0:
        n_avg = circles_per_ring if sc.scanning.sampling == "ring" else 1
        return white_sigma_from_net(n.net_uk_sqrt_s, 1.0 / sample_rate_hz, n_avg, n.radiometers)
    return n.white_sigma_mk


def one_over_f_attrs(sc: Scenario, geom: MissionGeometry, sigma_raw: float, n_avg: int):
    """The TOD attributes the noise estimate and the correlated likelihood need."""
    return {
        "noise_white_raw_mk": float(sigma_raw),
        "noise_circles_averaged": int(n_avg),
        "circles_per_ring": int(geom.law.circles_per_ring),
        "spin_rate_rpm": float(sc.scanning.spin_rate_rpm),
        "spin_period_s": float(geom.law.spin_period_s),
        "noise_psd_model": "ou_sum",
    }


def draw_one_over_f(sc: Scenario, geom: MissionGeometry, smp, sigma_raw, n_avg, rng):
    """The 1/f noise of a transit and the lowest frequency modelled (docs/noise.md).

    Every-circle mode: the raw process at the sample times. Ring mode: the raw process
    at the in-patch phases of every circle of each ring, averaged over the circles.
    """
    t = (smp.jd - smp.jd[0]) * 86400.0
    rate, n = sc.scanning.sample_rate_hz, sc.noise
    if n_avg == 1:
        f_min = default_f_min_hz(t, rate)
        return one_over_f_noise(t, sigma_raw, rate, n.f_knee_hz, n.slope, rng, f_min), f_min
    first = t - sc.scanning.pointing_period_h * 1800.0  # the ring's first circle
    period = geom.law.spin_period_s
    raw_span = first[-1] + (n_avg - 1) * period - first[0]
    f_min = default_f_min_hz([0.0, raw_span], rate)
    x = ring_averaged_one_over_f(
        first, smp.ring, n_avg, period, sigma_raw, rate, n.f_knee_hz, n.slope, rng, f_min
    )
    return x, f_min


def ring_attrs(sc: Scenario, planet: str, b_sub: float) -> dict:
    """Saturn's rings as simulated (``targets.rings``): the TOD attributes.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    planet : str
        The transit's planet (only Saturn has rings).
    b_sub : float
        The ring opening angle B (rad).

    Returns
    -------
    dict
        ``rings`` (bool) and, with rings, ``ring_hidden_km2``, ``ring_area_km2`` and
        ``ring_t_b_k`` (the central value of ``constants.SATURN_RING_TB_K`` at the
        scenario's ``targets.ring_frequency_ghz``) and that ``ring_frequency_ghz``.
    """
    if not (sc.targets.rings and planet == "saturn"):
        return {"rings": False}
    hidden, ring = saturn_ring_areas_km2(b_sub)
    return {
        "rings": True,
        "ring_hidden_km2": hidden,
        "ring_area_km2": ring,
        "ring_t_b_k": SATURN_RING_TB_K[float(sc.targets.ring_frequency_ghz)][0],
        "ring_frequency_ghz": float(sc.targets.ring_frequency_ghz),
    }


def transit_name(planet: str, number: int) -> str:
    """The transit's name as the paper writes it ("Jupiter I")."""
    return f"{planet.capitalize()} {ROMAN.get(number, str(number))}"


def precessing(geom: MissionGeometry) -> bool:
    """Whether the scan law is the continuous precessing one (:mod:`beaminfer.simulate.passes`)."""
    return geom.law.spin_axis_law == "precessing"


def planet_transits(sc: Scenario, geom: MissionGeometry, planet: str) -> list:
    """The transits of ``planet`` in time order: ring-index arrays (ring laws) or chunk-index
    arrays (precessing law, :func:`~beaminfer.simulate.passes.find_passes`)."""
    if precessing(geom):
        from beaminfer.simulate.passes import find_passes

        return find_passes(sc, geom, planet)
    h = math.radians(sc.scanning.patch_half_width_deg)
    return find_transits(geom, planet, sc.beam.x_star, h)


def simulate_transit(
    sc: Scenario, geom: MissionGeometry, planet: str, number: int, ring_ids, seed: int
):
    """Simulate one transit; returns its TOD Dataset.

    ``ring_ids`` is the transit of :func:`planet_transits`: its rings, or with the
    precessing law its chunks (every pass of the season).
    """
    beam = scenario_beam(sc)
    rng_point = np.random.default_rng([seed, PLANET_ORDER[planet], number, 0])
    rng_noise = np.random.default_rng([seed, PLANET_ORDER[planet], number, 1])
    extra = {}
    if precessing(geom):
        from beaminfer.simulate.passes import check_passes, pass_attrs, sample_passes

        smp = sample_passes(sc, geom, planet, ring_ids, beam, rng_point)
        if smp.jd.size == 0:
            raise BeamInferError(f"{transit_name(planet, number)}: no sample falls in the patch")
        check_passes(smp, transit_name(planet, number))
        extra = pass_attrs(smp, sc)
    else:
        smp = sample_transit(sc, geom, planet, ring_ids, beam, rng_point)
        if smp.jd.size == 0:
            raise BeamInferError(f"{transit_name(planet, number)}: no sample falls in the patch")
        check_coverage(smp, transit_name(planet, number))
    jd_mid = float(0.5 * (smp.jd.min() + smp.jd.max()))
    b_sub = float(
        sub_observer_latitude_rad(planet, jd_mid, geom.planet_direction(planet, jd_mid)[0])
    )
    area = disc_area_km2(planet, sc.targets.disc, b_sub)
    omega_sphere, omega_plane = main_beam_solid_angle_sr(beam)
    omega4 = omega_4pi_sr(omega_sphere, sc.beam.sidelobe_fraction)
    t_b = sc.targets.brightness_k(planet)
    rings = ring_attrs(sc, planet, b_sub)
    if rings["rings"]:  # T_b (A - hidden) + T_ring ring, planet_disc.saturn_ring_areas_km2
        tb_area = t_b * (area - rings["ring_hidden_km2"])
        tb_area += rings["ring_t_b_k"] * rings["ring_area_km2"]
        signal = planet_signal_mk(1.0, tb_area, smp.distance_km, smp.response, omega4)
        true_r_k = 1e3 * tb_area / np.mean(smp.distance_km) ** 2 / omega4
    else:
        signal = planet_signal_mk(t_b, area, smp.distance_km, smp.response, omega4)
    rate = sc.scanning.sample_rate_hz
    sigma = noise_sigma_mk(sc, rate, geom.law.circles_per_ring)
    noise = rng_noise.normal(0.0, sigma, smp.jd.size)
    n_avg = geom.law.circles_per_ring if sc.scanning.sampling == "ring" else 1
    sigma_raw = sigma * math.sqrt(n_avg)  # white rms per raw-rate sample
    noise_attrs = one_over_f_attrs(sc, geom, sigma_raw, n_avg)
    if sc.noise.f_knee_hz > 0:
        noise_1f, f_min = draw_one_over_f(sc, geom, smp, sigma_raw, n_avg, rng_noise)
        noise = noise + noise_1f
        noise_attrs["noise_f_min_hz"] = f_min
    mean_d = float(np.mean(smp.distance_km))
    attrs = {
        "title": f"beaminfer simulated transit: {transit_name(planet, number)}",
        "scenario_name": sc.name,
        SCENARIO_ATTR: sc.text,
        "seed": int(seed),
        "planet": planet,
        "transit_number": int(number),
        "event": transit_name(planet, number),
        "jd_start_tdb": geom.jd_start,
        "mission_start_tdb": sc.mission.start,
        "sampling": sc.scanning.sampling,
        "sample_step_arcmin": sc.scanning.sample_step_arcmin,
        "patch_half_width_deg": sc.scanning.patch_half_width_deg,
        "phase_step_rad": phase_step_rad(sc),
        "alpha_deg": sc.scanning.alpha_deg,
        "pointing_period_h": sc.scanning.pointing_period_h,
        "noise_sigma_mk": float(sigma),
        "f_knee_hz": sc.noise.f_knee_hz,
        "noise_slope": sc.noise.slope,
        **noise_attrs,
        "sample_rate_hz": rate,
        "pointing_error": sc.systematics.pointing_error,
        "pointing_error_arcmin": sc.systematics.pointing_error_arcmin,
        "smearing": bool(sc.systematics.smearing),
        "beam_kind": sc.beam.kind,
        "x_star_nominal": sc.beam.x_star,
        "y_star_nominal": sc.beam.y_star,
        "disc": sc.targets.disc,
        "disc_area_km2": area,
        "sub_latitude_deg": math.degrees(b_sub),
        "sub_latitude_jd_tdb": jd_mid,
        "t_b_k": t_b,
        "sidelobe_fraction": sc.beam.sidelobe_fraction,
        "omega_main_sr": omega_sphere,
        "omega_main_plane_sr": omega_plane,
        "solid_angle": "sphere",
        "omega_4pi_sr": omega4,
        "mean_distance_km": mean_d,
        "true_r_k_mk": true_r_k if rings["rings"] else 1e3 * t_b * area / mean_d**2 / omega4,
        **rings,
        "n_rings": int(1 + np.count_nonzero(smp.ring[1:] != smp.ring[:-1])),  # time order
        **geom.ephemeris_attrs(),
        **extra,
    }
    if sc.beam.kind == "gaussian":
        attrs.update(
            {
                "true_sigma_arcmin": sc.beam.sigma_arcmin,
                "true_r": sc.beam.r,
                "true_eps_deg": sc.beam.eps_deg,
                "true_x_star": sc.beam.x_star,
                "true_y_star": sc.beam.y_star,
            }
        )
    else:
        attrs["grid_file"] = sc.beam.grid_file
        attrs.update(grid_beam_attrs(beam))
    return make_dataset(smp, signal, noise, attrs)


def simulate(
    sc: Scenario,
    out_dir,
    *,
    seed: int | None = None,
    force: bool = False,
    progress: bool = True,
    check=None,
) -> list[Path]:
    """Simulate all transits of the scenario into ``out_dir``; returns the files written.

    All or nothing: every transit is written to a temporary file and the files are
    renamed into place together at the end, so that an error or an interrupt leaves
    none of them (and an earlier simulation's files, with ``force``, untouched).

    Parameters
    ----------
    sc : Scenario
        The scenario.
    out_dir : path-like
        The output folder.
    seed : int or None
        The simulation seed (default the scenario's).
    force : bool
        Overwrite existing TOD files.
    progress : bool
        Show a progress bar.
    check : callable, optional
        Called before the files are put in place (an interrupt latch's ``check``).

    Returns
    -------
    list of Path
        The TOD files, one per transit.
    """
    seed = sc.seed if seed is None else seed
    out_dir = Path(out_dir)
    wanted = [(p, k) for p in sc.targets.planets for k in sc.targets.transits]
    paths = {(p, k): out_dir / f"{p}_{k}.nc" for p, k in wanted}
    refuse_existing(paths.values(), force)
    geom = build_geometry(sc)
    found = {p: planet_transits(sc, geom, p) for p in sc.targets.planets}
    for p, k in wanted:
        if k > len(found[p]):
            raise BeamInferError(
                f"targets.transits: {p} has only {len(found[p])} transit(s) in this mission, "
                f"transit {k} asked for"
            )
    bar = tqdm(wanted, desc="transits", disable=not progress)
    with atomic_group(paths.values(), force=force, check=check) as tmps:
        for (p, k), tmp in zip(bar, tmps, strict=True):
            write_tod(simulate_transit(sc, geom, p, k, found[p][k - 1], seed), tmp, force=True)
    return list(paths.values())


__all__ = ["simulate", "simulate_transit", "transit_name", "__version__"]
