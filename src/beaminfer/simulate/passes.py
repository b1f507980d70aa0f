"""Planet passes of a precessing-spin mission (LiteBIRD): every sample near the planet.

With ``scanning.spin_axis_law = "precessing"`` (:mod:`beaminfer.geometry.precession`)
each sample has its own pointing and a planet is crossed once per sweep, at a different
angle each time, a few times a day. The mission is cut into chunks of
:data:`CHUNK_S` seconds; a chunk is kept when, at its middle time, the detector's line
of sight is closer to the planet than the patch's half-diagonal plus the distance any
line of sight can move in half a chunk (:func:`~beaminfer.geometry.precession.max_angular_speed`),
so no sample in the patch is missed. Only the kept chunks are sampled at the full rate,
block by block (:data:`BLOCK_CHUNKS` chunks at a time), so memory is bounded by the
kept samples, not by the mission's.

Frames: the detector frame (x_D, y_D, z_D) of ``beam.detector_quat``
(:func:`~beaminfer.geometry.precession.detector_axes`); the TOD's ``x_t``, ``y_t`` are
the planet's direction cosines g.x_D, g.y_D and the beam (centre ``beam.x_star``,
``beam.y_star``, orientation ``beam.eps_deg`` from x_D) is the detector's, so that a
fit across passes measures the beam's orientation psi and the pointing offset in the
detector frame. A *pass* is a run of kept samples without a gap above :data:`PASS_GAP_S`;
it is the TOD's ``ring`` (one pointing offset per pass in the pointing model: a small
rotation of the detector frame moving the line of sight by d1 along x_D, d2 along y_D,
so dx/dd1 = dy/dd2 = -z and the cross terms vanish). Passes further apart than
:data:`TRANSIT_GAP_DAYS` belong to different transits (visibility seasons).

The anti-solar axis and the planet are evaluated exactly every :data:`KNOT_S` seconds and
interpolated linearly (normalised) in between for the search; the kept chunks' planet
directions are exact at the chunk ends and linear within the chunk (the planet moves
< 1e-6 rad in a chunk seen from L2).
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.config.scenario import Scenario
from beaminfer.constants import SECONDS_PER_DAY
from beaminfer.errors import BeamInferError
from beaminfer.geometry.precession import (
    boresight_frames,
    detector_axes,
    max_angular_speed,
    phase_rad,
)
from beaminfer.geometry.scanning import antisolar_axes
from beaminfer.simulate.mission import MissionGeometry
from beaminfer.simulate.transits import TransitSamples, draw_pointing_offsets

#: Search chunk length (s).
CHUNK_S = 10.0
#: Chunks handled at once (memory bound of the search and of the sampling).
BLOCK_CHUNKS = 20000
#: Knot spacing of the interpolated anti-solar axis and planet directions (s).
KNOT_S = 600.0
#: Kept samples further apart than this belong to different passes (s).
PASS_GAP_S = 60.0
#: Passes further apart than this belong to different transits (days).
TRANSIT_GAP_DAYS = 5.0
#: A transit needs at least this many passes (crossing angles) to measure the beam's psi.
MIN_PASSES = 3
#: The highest response sampled must reach this fraction of the peak.
MIN_PEAK_RESPONSE = 0.5


def detector_rotation(quat) -> np.ndarray:
    """R_D: the detector's axes on the boresight frame (columns), from (x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(quat, dtype=float)).as_matrix()


def _law_kwargs(geom: MissionGeometry) -> dict:
    law = geom.law
    return {
        "kappa_rad": math.radians(law.precession_amplitude_deg),
        "beta_rad": math.radians(law.alpha_deg),
        "precession_s": law.precession_period_days * SECONDS_PER_DAY,
        "spin_s": law.spin_period_s,
        "phi_p0": math.radians(law.precession_phase_deg),
        "phi_s0": math.radians(law.spin_phase_deg),
    }


def _interp_unit(t_knots, v_knots, t) -> np.ndarray:
    v = np.stack([np.interp(t, t_knots, v_knots[:, k]) for k in range(3)], -1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class PassScanner:
    """The precessing law's pointing and a planet's direction over one mission.

    Parameters
    ----------
    sc : Scenario
        The (detector's) scenario; its ``beam.detector_quat`` fixes the detector frame.
    geom : MissionGeometry
        The mission geometry.
    planet : str
        The planet.
    """

    def __init__(self, sc: Scenario, geom: MissionGeometry, planet: str):
        self.sc, self.geom, self.planet = sc, geom, planet
        self.kw = _law_kwargs(geom)
        self.rot = detector_rotation(sc.beam.detector_quat)
        self.duration_s = sc.mission.duration_days * SECONDS_PER_DAY
        n_knots = int(math.ceil(self.duration_s / KNOT_S)) + 2
        self.t_knots = np.arange(n_knots) * KNOT_S
        jd = geom.jd_start + self.t_knots / SECONDS_PER_DAY
        self.a_knots = antisolar_axes(geom.orbit.antisolar_unit(jd))
        self.g_knots, _ = geom.planet_direction(planet, jd)

    def frames(self, t_s):
        """Detector axes (x_D, y_D, z_D), each (n, 3), at seconds ``t_s``."""
        a = _interp_unit(self.t_knots, self.a_knots, t_s)
        a[..., 2] = 0.0
        a /= np.linalg.norm(a, axis=-1, keepdims=True)
        return detector_axes(*boresight_frames(a, t_s, **self.kw), self.rot)

    def near_chunks(self, half_width: float) -> np.ndarray:
        """Indices of the chunks whose samples may see the planet in the patch."""
        b = self.sc.beam
        n_chunks = int(math.ceil(self.duration_s / CHUNK_S))
        speed = max_angular_speed(self.kw["precession_s"], self.kw["spin_s"])
        reach = (
            math.asin(min(1.0, math.sqrt(2.0) * half_width + math.hypot(b.x_star, b.y_star)))
            + 0.5 * CHUNK_S * speed
            + 1e-3
        )
        cos_reach = math.cos(reach)
        keep = []
        for c0 in range(0, n_chunks, BLOCK_CHUNKS):
            c = np.arange(c0, min(n_chunks, c0 + BLOCK_CHUNKS))
            t_mid = (c + 0.5) * CHUNK_S
            _, _, z_d = self.frames(t_mid)
            g = _interp_unit(self.t_knots, self.g_knots, t_mid)
            keep.append(c[np.sum(g * z_d, -1) > cos_reach])
        return np.concatenate(keep) if keep else np.zeros(0, np.int64)

    def sample_chunks(self, chunks, half_width: float) -> dict:
        """The full-rate samples of ``chunks`` inside the patch (arrays keyed by name)."""
        rate = self.sc.scanning.sample_rate_hz
        b = self.sc.beam
        parts: dict[str, list] = {k: [] for k in ("t", "x", "y", "z", "d", "sx", "sy")}
        for i0 in range(0, len(chunks), BLOCK_CHUNKS // 10):
            block = np.asarray(chunks[i0 : i0 + BLOCK_CHUNKS // 10])
            j_lo = np.ceil(block * CHUNK_S * rate).astype(np.int64)
            j_hi = np.ceil((block + 1) * CHUNK_S * rate).astype(np.int64)
            counts = j_hi - j_lo
            which = np.repeat(np.arange(block.size), counts)
            j = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
            j = j + j_lo[which]
            t = j / rate
            t = t[t < self.duration_s]
            which = which[: t.size]
            t0, t1 = block * CHUNK_S, (block + 1) * CHUNK_S
            jd_ends = self.geom.jd_start + np.concatenate([t0, t1]) / SECONDS_PER_DAY
            g_ends, d_ends = self.geom.planet_direction(self.planet, jd_ends)
            f = ((t - t0[which]) / CHUNK_S)[:, None]
            ga, gb = g_ends[: block.size][which], g_ends[block.size :][which]
            g = ga + f * (gb - ga)
            g /= np.linalg.norm(g, axis=-1, keepdims=True)
            d = d_ends[: block.size][which] + f[:, 0] * (
                d_ends[block.size :][which] - d_ends[: block.size][which]
            )
            x_d, y_d, z_d = self.frames(t)
            x, y, z = (np.sum(g * v, -1) for v in (x_d, y_d, z_d))
            keep = (np.abs(x - b.x_star) <= half_width) & (np.abs(y - b.y_star) <= half_width)
            keep &= z > 0
            if not np.any(keep):
                continue
            t, g = t[keep], g[keep]
            half = 0.5 / rate
            xa, ya, _ = self.frames(t + half)
            xb, yb, _ = self.frames(t - half)
            for key, val in (
                ("t", t),
                ("x", x[keep]),
                ("y", y[keep]),
                ("z", z[keep]),
                ("d", d[keep]),
                ("sx", np.sum(g * (xa - xb), -1)),
                ("sy", np.sum(g * (ya - yb), -1)),
            ):
                parts[key].append(val)
        return {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in parts.items()}


def pass_numbers(t_s: np.ndarray) -> np.ndarray:
    """Pass index of each (time-ordered) sample: a new pass after a gap > PASS_GAP_S."""
    if t_s.size == 0:
        return np.zeros(0, np.int64)
    return np.concatenate([[0], np.cumsum(np.diff(t_s) > PASS_GAP_S)]).astype(np.int64)


def find_passes(sc: Scenario, geom: MissionGeometry, planet: str) -> list[np.ndarray]:
    """Chunk-index arrays, one per transit (season) in time order, near ``planet``.

    Parameters
    ----------
    sc : Scenario
        The scenario (precessing law).
    geom : MissionGeometry
        Its geometry.
    planet : str
        The planet.

    Returns
    -------
    list of numpy.ndarray
        The chunks of each transit; passes more than :data:`TRANSIT_GAP_DAYS` apart
        start a new transit.
    """
    h = math.radians(sc.scanning.patch_half_width_deg)
    chunks = PassScanner(sc, geom, planet).near_chunks(h)
    if chunks.size == 0:
        return []
    gap = TRANSIT_GAP_DAYS * SECONDS_PER_DAY / CHUNK_S
    breaks = np.flatnonzero(np.diff(chunks) > gap) + 1
    return [c for c in np.split(chunks, breaks) if c.size > 0]


def crossing_angles_deg(ring: np.ndarray, smear_x: np.ndarray, smear_y: np.ndarray):
    """Each pass's direction of motion of the planet in the detector frame (deg, from x_D)."""
    out = []
    for r in np.unique(ring):
        m = ring == r
        out.append(math.degrees(math.atan2(np.mean(smear_y[m]), np.mean(smear_x[m]))))
    return np.asarray(out)


def sample_passes(
    sc: Scenario,
    geom: MissionGeometry,
    planet: str,
    chunks: np.ndarray,
    beam,
    rng: np.random.Generator,
) -> TransitSamples:
    """The samples of one transit's passes (module notes), with the true response.

    Parameters
    ----------
    sc : Scenario
        The (detector's) scenario.
    geom : MissionGeometry
        Its geometry.
    planet : str
        The planet.
    chunks : numpy.ndarray
        The transit's chunks (:func:`find_passes`).
    beam : GaussianBeam
        The true beam in the detector frame.
    rng : numpy.random.Generator
        Draws the pointing offsets (one per pass).

    Returns
    -------
    TransitSamples
        ``ring`` is the pass number since the mission start.
    """
    h = math.radians(sc.scanning.patch_half_width_deg)
    scanner = PassScanner(sc, geom, planet)
    s = scanner.sample_chunks(chunks, h)
    t = s["t"]
    # pass numbers counted from the mission start: the transit's first chunk's passes
    ring = pass_numbers(t)
    ring_ids = np.unique(ring)
    offsets = draw_pointing_offsets(sc, ring_ids.size, rng)
    zero = np.zeros_like(t)
    jac = np.stack([-s["z"], zero, zero, -s["z"]])
    x_true = s["x"] - s["z"] * offsets[ring, 0]
    y_true = s["y"] - s["z"] * offsets[ring, 1]
    y_sys = sc.systematics
    n_sub = y_sys.smearing_oversample if y_sys.smearing else 1
    response = np.zeros_like(t)
    for f in (np.arange(n_sub) + 0.5) / n_sub - 0.5:
        response += beam.response(x_true + f * s["sx"], y_true + f * s["sy"])
    response /= n_sub
    return TransitSamples(
        jd=geom.jd_start + t / SECONDS_PER_DAY,
        ring=ring,
        circle=np.zeros(t.size, np.int32),
        spin_phase_rad=phase_rad(t, scanner.kw["spin_s"], scanner.kw["phi_s0"]),
        x_t=s["x"],
        y_t=s["y"],
        distance_km=s["d"],
        response=response,
        jac=jac,
        smear=np.stack([s["sx"], s["sy"]]),
        ring_ids=ring_ids,
        pointing_offset_rad=offsets,
    )


def check_passes(smp: TransitSamples, event: str) -> None:
    """Refuse a transit with fewer than :data:`MIN_PASSES` passes or that misses the peak."""
    n = int(np.unique(smp.ring).size)
    if n < MIN_PASSES:
        raise BeamInferError(
            f"{event}: {n} pass(es) through the patch, at least {MIN_PASSES} needed to measure "
            "the beam's orientation; lengthen mission.duration_days"
        )
    peak = float(np.max(smp.response))
    if not peak >= MIN_PEAK_RESPONSE:
        raise BeamInferError(
            f"{event}: the passes miss the beam centre (highest response {peak:.3g} of the "
            f"peak, below {MIN_PEAK_RESPONSE}); lengthen mission.duration_days"
        )


def pass_attrs(smp: TransitSamples, sc: Scenario) -> dict:
    """The TOD attributes of a precessing-law transit: frame, law, passes, crossing angles."""
    law = sc.scanning
    angles = crossing_angles_deg(smp.ring, smp.smear[0], smp.smear[1])
    return {
        "spin_axis_law": "precessing",
        "tod_frame": "detector",
        "detector_quat": np.asarray(sc.beam.detector_quat, dtype=float),
        "precession_angle_deg": law.precession_amplitude_deg,
        "precession_period_min": law.precession_period_days * 1440.0,
        "spin_rate_rpm": law.spin_rate_rpm,
        "n_passes": int(angles.size),
        "crossing_angles_deg": angles,
        "pass_ring": "ring = pass number since the mission start (gap > 60 s: new pass)",
    }
