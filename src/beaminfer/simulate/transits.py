"""Find the pointing periods that bring a planet into the beam patch, and sample them.

A transit costs work proportional to its samples: only the arcs of the rings
whose scan circle passes through the patch (a square of half-width h around
the beam centre in the x_T-y_T plane) are evaluated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.config.scenario import Scenario
from beaminfer.constants import RAD_PER_ARCMIN, SECONDS_PER_DAY
from beaminfer.errors import BeamInferError
from beaminfer.geometry.frames import rotate_small, telescope_frame
from beaminfer.simulate.mission import MissionGeometry

#: Rings further apart than this many periods belong to different transits.
TRANSIT_GAP_RINGS = 5


def ring_mid_jd(geom: MissionGeometry, ring_ids) -> np.ndarray:
    """TDB Julian date of the middle of each ring."""
    return geom.rings.jd_start[ring_ids] + geom.law.pointing_period_h / 48.0


def find_transits(geom: MissionGeometry, planet: str, x_star: float, half_width: float):
    """Ring-index arrays, one per transit in time order, that can see the planet in the patch.

    Near the crossing the planet's x_T is sin(alpha - theta), theta its angle
    from the spin axis; a ring is kept when that lies within the patch (with a
    margin for the phase dependence off the crossing, second order in h).
    """
    ids = np.arange(len(geom.rings))
    g, _ = geom.planet_direction(planet, ring_mid_jd(geom, ids))
    cos_t = np.clip(np.sum(g * geom.rings.s, axis=-1), -1.0, 1.0)
    x_cross = np.sin(geom.alpha_rad - np.arccos(cos_t))
    margin = 0.6 * half_width**2 + 2e-3
    hit = ids[np.abs(x_cross - x_star) < half_width + margin]
    if hit.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(hit) > TRANSIT_GAP_RINGS) + 1
    return [chunk for chunk in np.split(hit, breaks) if chunk.size > 0]


@dataclass
class TransitSamples:
    """The samples of one transit (arrays of equal length) and per-ring quantities."""

    jd: np.ndarray
    ring: np.ndarray
    circle: np.ndarray
    spin_phase_rad: np.ndarray
    x_t: np.ndarray
    y_t: np.ndarray
    distance_km: np.ndarray
    response: np.ndarray  # true beam response J (with pointing error and smearing)
    jac: np.ndarray  # (4, n): dx/dd1, dx/dd2, dy/dd1, dy/dd2 per radian
    smear: np.ndarray  # (2, n): change of (x, y) over one sample
    ring_ids: np.ndarray  # rings of the transit
    pointing_offset_rad: np.ndarray  # (n_rings, 2) true spin-axis offsets (d1, d2)


#: A transit must sample the beam at least this close to its peak response: else the
#: patch misses the planet.
MIN_PEAK_RESPONSE = 0.5
#: The first and last rings of a transit must see the beam below -25 dB of its peak:
#: else the mission window (or a gap) cuts the transit through the main beam.
MAX_EDGE_RESPONSE = 10.0**-2.5


def check_coverage(smp: TransitSamples, event: str) -> None:
    """Refuse a transit whose samples miss the beam centre or cut the main beam off.

    Parameters
    ----------
    smp : TransitSamples
        The transit's samples; ``response`` is the true beam response J (peak 1).
    event : str
        The transit's name, for the message.

    Raises
    ------
    BeamInferError
        When max J < :data:`MIN_PEAK_RESPONSE` (the patch misses the planet) or the
        first or last sampled ring has max J above :data:`MAX_EDGE_RESPONSE` times the
        peak (the transit is cut, e.g. by ``mission.duration_days``).
    """
    peak = float(np.max(smp.response))
    if not peak >= MIN_PEAK_RESPONSE:
        raise BeamInferError(
            f"{event}: the patch misses the planet (the highest beam response sampled is "
            f"{peak:.3g} of the peak, below {MIN_PEAK_RESPONSE}); check mission.start, "
            "mission.duration_days and scanning.patch_half_width_deg"
        )
    rings = np.unique(smp.ring)
    for label, ring in (("first", rings[0]), ("last", rings[-1])):
        edge = float(np.max(smp.response[smp.ring == ring]))
        if edge > MAX_EDGE_RESPONSE * peak:
            raise BeamInferError(
                f"{event}: the transit is cut through the main beam (its {label} ring sees "
                f"the beam at {10.0 * math.log10(edge / peak):.1f} dB of the peak, above "
                "-25 dB); lengthen mission.duration_days or move mission.start"
            )


def phase_step_rad(sc: Scenario) -> float:
    """Spin-phase step: an integer number of samples per circle, ~ the configured step."""
    s = sc.scanning
    step = s.sample_step_arcmin * RAD_PER_ARCMIN / math.sin(math.radians(s.alpha_deg))
    return 2.0 * math.pi / round(2.0 * math.pi / step)


def draw_pointing_offsets(sc: Scenario, n: int, rng: np.random.Generator) -> np.ndarray:
    """Spin-axis offsets (rad), one (d1, d2) pair per repointing."""
    y = sc.systematics
    a = y.pointing_error_arcmin * RAD_PER_ARCMIN
    if y.pointing_error == "none" or a == 0:
        return np.zeros((n, 2))
    if y.pointing_error == "uniform":  # the paper: magnitude uniform in [0, a], random direction
        mag = rng.uniform(0.0, a, n)
        ang = rng.uniform(0.0, 2.0 * np.pi, n)
        return np.stack([mag * np.cos(ang), mag * np.sin(ang)], axis=-1)
    return rng.normal(0.0, a, (n, 2))


def sample_transit(
    sc: Scenario,
    geom: MissionGeometry,
    planet: str,
    ring_ids: np.ndarray,
    beam,
    rng: np.random.Generator,
) -> TransitSamples:
    """Sample every arc of a transit's rings that falls in the patch."""
    s = sc.scanning
    h = math.radians(s.patch_half_width_deg)
    dphi = phase_step_rad(sc)
    rings = geom.rings.take(ring_ids)
    offsets = draw_pointing_offsets(sc, len(ring_ids), rng)
    alpha = geom.alpha_rad
    spin_period_d = geom.law.spin_period_s / SECONDS_PER_DAY
    n_circ = geom.law.circles_per_ring if s.sampling == "circle" else 1

    g_mid, _ = geom.planet_direction(planet, ring_mid_jd(geom, ring_ids))
    cos_t = np.clip(np.sum(g_mid * rings.s, axis=-1), -1.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_t**2)
    phi_g = np.arctan2(np.sum(g_mid * rings.e2, -1), np.sum(g_mid * rings.e1, -1))
    lo = np.arcsin(np.clip((beam.y_star - h) / sin_t, -1, 1))
    hi = np.arcsin(np.clip((beam.y_star + h) / sin_t, -1, 1))

    n_sub = sc.systematics.smearing_oversample if sc.systematics.smearing else 1
    sub = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    phases = []
    for i in range(len(ring_ids)):
        j = np.arange(
            math.floor((phi_g[i] + lo[i]) / dphi) - 2, math.ceil((phi_g[i] + hi[i]) / dphi) + 3
        )
        phases.append(np.sort(np.mod(j * dphi, 2.0 * np.pi)))  # sorted: time order
    # rows of jd, phase, x, y, distance, J, 4 Jacobian rows, 2 smear rows; ring and circle
    n_max = n_circ * sum(p.size for p in phases)
    f = np.empty((12, n_max))
    n = np.empty((2, n_max), dtype=np.int64)
    # one buffer for every ring's (M, C, P) products: fresh large arrays per ring would
    # each be a new memory mapping, and page faults would cost more than the arithmetic
    n_vec = _N_FIXED + 2 * n_sub
    buf = np.empty(n_vec * n_circ * max(p.size for p in phases))
    pos = 0
    for i, phase in enumerate(phases):
        frac = phase / (2.0 * np.pi)  # time within the circle, in spin periods
        if s.sampling == "circle":  # the planet at each circle start, linear within a circle
            t0 = rings.jd_start[i] + np.arange(n_circ + 1) * spin_period_d
        else:  # ring-averaged samples, evaluated at the middle of the pointing period
            t0 = (
                rings.jd_start[i]
                + geom.law.pointing_period_h / 48.0
                + np.array([0.0, 1.0]) * spin_period_d
            )
        g0, d0 = geom.planet_direction(planet, t0)
        own_frames = n_sub > 1 or bool(np.any(offsets[i]))
        vectors = _phase_vectors(rings, i, alpha, phase, dphi, sub, offsets[i], own_frames)
        # g(c, p) = unit(a_c + f_p b_c), a_c = g0[c], b_c = g0[c+1] - g0[c]: every quantity
        # below is g.v for a per-phase vector v, one matrix product per ring, (M, C, P)
        a, b = g0[:-1], g0[1:] - g0[:-1]
        w = np.concatenate([vectors, vectors * frac[:, None]], axis=-1).transpose(0, 2, 1)
        dots = buf[: len(vectors) * a.shape[0] * phase.size].reshape(
            len(vectors), a.shape[0], phase.size
        )
        np.matmul(np.hstack([a, b]), w, out=dots)
        dots /= np.sqrt(
            np.sum(a * a, -1)[:, None]
            + 2.0 * np.sum(a * b, -1)[:, None] * frac
            + np.sum(b * b, -1)[:, None] * frac**2
        )
        keep = (np.abs(dots[0] - beam.x_star) <= h) & (np.abs(dots[1] - beam.y_star) <= h)
        k = int(np.count_nonzero(keep))
        if k == 0:
            continue
        flat = dots.reshape(len(dots), -1)
        if k == keep.size:
            kept = flat
        else:  # (M, K), gathered row by row into the output where it goes
            kept = np.empty((len(dots), k)) if own_frames else None
            for r, row in enumerate(flat):
                dest = kept[r] if kept is not None else f[_OUT_ROWS[r], pos : pos + k]
                np.compress(keep.ravel(), row, out=dest)
        circ, p_idx = np.nonzero(keep)
        out = f[:, pos : pos + k]
        out[0] = t0[circ] + frac[p_idx] * spin_period_d
        out[1] = phase[p_idx]
        if kept is not None:
            out[_OUT_ROWS] = kept[:_N_FIXED]
        out[4] = d0[circ] + (d0[circ + 1] - d0[circ]) * frac[p_idx]
        if own_frames:  # the true frame: pointing error, smearing sub-samples
            out[5] = 0.0
            for m in range(n_sub):
                out[5] += beam.response(kept[_N_FIXED + 2 * m], kept[_N_FIXED + 2 * m + 1])
            out[5] /= n_sub
        else:
            out[5] = beam.response(out[2], out[3])
        n[0, pos : pos + k] = ring_ids[i]
        n[1, pos : pos + k] = circ
        pos += k
    f, n = f[:, :pos], n[:, :pos]
    return TransitSamples(
        jd=f[0],
        ring=n[0],
        circle=n[1].astype(np.int32),
        spin_phase_rad=f[1],
        x_t=f[2],
        y_t=f[3],
        distance_km=f[4],
        response=f[5],
        jac=f[6:10],
        smear=f[10:12],
        ring_ids=np.asarray(ring_ids),
        pointing_offset_rad=offsets,
    )


#: per-phase vectors before the response frames: x_T, y_T, the four Jacobian rows, smear x, y
_N_FIXED = 8
#: the output row of each of those vectors' products
_OUT_ROWS = [2, 3, 6, 7, 8, 9, 10, 11]


def _phase_vectors(rings, i, alpha, phase, dphi, sub, offset, own_frames=True):
    """(8 [+ 2 n_sub], P, 3) vectors v whose products g.v give, in order: x, y (nominal
    frame); dx/dd1, dx/dd2, dy/dd1, dy/dd2 (pointing Jacobian, per radian); the change
    of x and y over one sample; with ``own_frames``, x and y in the true frame (pointing
    error applied) at each smearing sub-sample."""
    s_, e1, e2 = rings.s[i], rings.e1[i], rings.e2[i]
    x_t, y_t, _ = telescope_frame(s_, e1, e2, alpha, phase)
    # x' = x + omega.(x_T x g) with omega = d1 e2 - d2 e1 (frames.pointing_jacobian):
    # omega.(x_T x g) = g.(omega x x_T)
    jac = [np.cross(e2, x_t), -np.cross(e1, x_t), np.cross(e2, y_t), -np.cross(e1, y_t)]
    xa, ya, _ = telescope_frame(s_, e1, e2, alpha, phase + dphi / 2)
    xb, yb, _ = telescope_frame(s_, e1, e2, alpha, phase - dphi / 2)
    vecs = [x_t, y_t, *jac, xa - xb, ya - yb]
    if not own_frames:
        return np.stack(vecs)
    d1, d2 = offset
    omega = d1 * e2 - d2 * e1
    for f in sub:
        xs_t, ys_t, _ = telescope_frame(s_, e1, e2, alpha, phase + f * dphi)
        if d1 or d2:
            xs_t, ys_t = rotate_small(xs_t, omega), rotate_small(ys_t, omega)
        vecs += [xs_t, ys_t]
    return np.stack(vecs)


def omega_4pi_sr(omega_main_sr: float, sidelobe_fraction: float) -> float:
    """Omega_4pi = Omega_main / (1 - f_sl)."""
    return omega_main_sr / (1.0 - sidelobe_fraction)


def planet_signal_mk(t_b_k: float, area_km2: float, distance_km, response, omega4pi_sr: float):
    """Eq. 2: T = T_b (area / d^2) J / Omega_4pi, in mK."""
    return 1e3 * t_b_k * area_km2 / np.asarray(distance_km) ** 2 * response / omega4pi_sr
