"""Straylight TOD by the paper's Eq. 2 and its averaged HEALPix maps.

For a body of temperature T_body subtending Omega_body at beam-frame direction
(theta, phi), Eq. 2 gives the antenna temperature

    T = T_body Omega_body G(theta, phi) / integral_4pi G dOmega,

valid when the body is small against the scale on which G varies (true in the
far sidelobes). Maps: each sample is binned by the direction of its beam axis
z_b, HEALPix RING, ecliptic coordinates (COORDSYS 'E'); a pixel holds the mean
of the samples that fell in it.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR
from beaminfer.errors import ScenarioError

TOTAL = "total"


def beam_frame_matrix(x_star: float, y_star: float) -> np.ndarray:
    """Beam-frame axes in telescope coordinates: columns x_b, y_b, z_b.

    The paper's convention (Sect. 2.2): the beam frame is the telescope frame
    rotated about the axis orthogonal to p and b by the angle that takes p onto
    b, where b = (x*, y*, sqrt(1 - x*^2 - y*^2)) in telescope coordinates.
    """
    rho2 = x_star**2 + y_star**2
    if rho2 >= 1.0:
        raise ScenarioError(f"beam centre (x*, y*) = ({x_star}, {y_star}) is not on the sphere")
    b = np.array([x_star, y_star, np.sqrt(1.0 - rho2)])
    rho = np.sqrt(rho2)
    if rho == 0.0:
        return np.eye(3)
    k = np.array([-y_star, x_star, 0.0]) / rho  # unit(z x b)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    sin_b, cos_b = rho, b[2]
    return np.eye(3) + sin_b * kx + (1.0 - cos_b) * (kx @ kx)


def beam_frames(x_t, y_t, z_t, matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_b, y_b, z_b) from telescope axes (..., 3) and :func:`beam_frame_matrix`."""
    m = np.asarray(matrix)
    out = []
    for col in range(3):
        out.append(m[0, col] * x_t + m[1, col] * y_t + m[2, col] * z_t)
    return tuple(out)


def _dot(a: np.ndarray, g: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, g)


def straylight_tod_k(
    gain_dircos, norm_sr: float, frames, direction, solid_angle_sr, temperature_k: float
) -> np.ndarray:
    """Eq. 2 for every sample.

    Parameters
    ----------
    gain_dircos : a pattern's ``gain_dircos(x, y, z)`` (beam-frame direction cosines).
    norm_sr : the pattern's 4 pi integral (same normalisation as ``gain_dircos``).
    frames : (x_b, y_b, z_b), arrays (..., 3) of unit vectors.
    direction : body unit vector(s), broadcastable to the frames (e.g. (B, 1, 3)).
    solid_angle_sr : body solid angle, broadcastable to the frames' leading shape.
    temperature_k : body temperature.
    """
    x_b, y_b, z_b = frames
    g = np.asarray(direction, dtype=float)
    gain = gain_dircos(_dot(x_b, g), _dot(y_b, g), _dot(z_b, g))
    return (temperature_k / norm_sr) * np.asarray(solid_angle_sr) * gain


@dataclass
class StraylightMaps:
    """Per-pixel sums and hits; :meth:`mean_map` gives the averaged contamination (K)."""

    nside: int
    names: tuple[str, ...]
    hits: np.ndarray
    sums_k: dict[str, np.ndarray]
    tod_max_k: dict[str, float] = field(default_factory=dict)
    n_samples: int = 0

    @classmethod
    def empty(cls, nside: int, names) -> StraylightMaps:
        """Zero maps for ``names`` plus the total."""
        import healpy as hp

        npix = hp.nside2npix(nside)
        names = tuple(names) + (TOTAL,)
        return cls(
            nside,
            names,
            np.zeros(npix, dtype=np.int64),
            {n: np.zeros(npix) for n in names},
            {n: -np.inf for n in names},
        )

    def add(self, pix: np.ndarray, tod_k: dict[str, np.ndarray]) -> None:
        """Bin samples at RING pixels ``pix`` with values ``tod_k[name]`` (total added here)."""
        npix = self.hits.size
        pix = np.ravel(pix)
        self.hits += np.bincount(pix, minlength=npix)
        total = np.zeros(pix.size)
        for n in self.names:
            if n == TOTAL:
                v = total
            else:
                v = np.ravel(tod_k[n])
                total += v
            self.sums_k[n] += np.bincount(pix, weights=v, minlength=npix)
            if v.size:
                self.tod_max_k[n] = max(self.tod_max_k[n], float(v.max()))
        self.n_samples += pix.size

    def merge(self, other: StraylightMaps) -> None:
        """Add another accumulator's content (same nside and names)."""
        self.hits += other.hits
        for n in self.names:
            self.sums_k[n] += other.sums_k[n]
            self.tod_max_k[n] = max(self.tod_max_k[n], other.tod_max_k[n])
        self.n_samples += other.n_samples

    def mean_map(self, name: str = TOTAL) -> np.ndarray:
        """Averaged contamination (K) per pixel, ``healpy.UNSEEN`` where unobserved."""
        import healpy as hp

        if name not in self.sums_k:
            raise ScenarioError(f"no straylight map {name!r}: have {list(self.names)}")
        m = np.full(self.hits.size, hp.UNSEEN)
        seen = self.hits > 0
        m[seen] = self.sums_k[name][seen] / self.hits[seen]
        return m

    def summary(self) -> dict:
        """Max, rms (about zero), mean and min of each averaged map over observed pixels."""
        seen = self.hits > 0
        out = {
            "nside": self.nside,
            "n_samples": int(self.n_samples),
            "observed_sky_fraction": float(seen.mean()),
            "maps": {},
        }
        for n in self.names:
            m = self.sums_k[n][seen] / self.hits[seen]
            out["maps"][n] = {
                "max_k": float(m.max()) if m.size else None,
                "min_k": float(m.min()) if m.size else None,
                "mean_k": float(m.mean()) if m.size else None,
                "rms_k": float(np.sqrt(np.mean(m**2))) if m.size else None,
                "std_k": float(m.std()) if m.size else None,
                "tod_max_k": self.tod_max_k[n],
            }
        return out


def simulate_straylight(
    pattern,
    scan,
    bodies=None,
    *,
    nside: int = 128,
    x_star: float = DESIGN_X_STAR,
    y_star: float = DESIGN_Y_STAR,
    block_rings: int = 24,
    n_workers: int = 2,
    norm_sr: float | None = None,
    progress=None,
) -> StraylightMaps:
    """A year (or ``scan.duration_days``) of straylight maps for ``bodies``.

    Parameters
    ----------
    pattern : an object with ``gain_dircos`` and ``integral_4pi`` (beam frame).
    scan : :class:`beaminfer.studies.straylight.scan_simple.SimpleScan` or any object with
        its ``ring_times``, ``spin_axes``, ``ring_bases``, ``frame_coefficients``,
        ``n_rings``, ``n_per_ring`` and ``l2_distance_km``.
    bodies : :class:`~beaminfer.studies.straylight.bodies.Body` tuple; default Sun, Earth, Moon.
    nside : HEALPix resolution of the maps (RING, ecliptic).
    x_star, y_star : beam centre in the telescope frame (default 30 GHz, Table 1).
    block_rings : rings per vectorised block (memory ~ 0.3 MB per ring).
    n_workers : threads (numpy releases the GIL in the heavy loops).
    norm_sr : the pattern's 4 pi integral; computed if not given.
    progress : callable ``progress(n_rings_done)`` or None.
    """
    import healpy as hp

    from beaminfer.studies.straylight.bodies import (
        barycentric_position_km,
        default_bodies,
        l2_position_km,
        view_bodies,
    )

    if not hp.isnsideok(nside):
        raise ScenarioError(f"nside={nside} is not a power of 2")
    bodies = default_bodies() if bodies is None else tuple(bodies)
    norm = float(pattern.integral_4pi()) if norm_sr is None else float(norm_sr)
    times = scan.ring_times()
    sc = l2_position_km(times, scan.l2_distance_km)
    views = view_bodies(sc, times, bodies)
    sun = barycentric_position_km("sun", times) - sc
    spins = scan.spin_axes(sun / np.linalg.norm(sun, axis=1, keepdims=True))
    matrix = beam_frame_matrix(x_star, y_star)
    names = tuple(b.name for b in bodies)
    # beam axes along the circle on each ring's (s, u, v) basis: the same for every ring
    coef = np.einsum("kc,knj->cnj", matrix, scan.frame_coefficients())  # (x_b y_b z_b, n, 3)
    n = scan.n_per_ring
    coef_flat = coef.transpose(2, 0, 1).reshape(3, 3 * n)

    def run_block(r0: int, acc: StraylightMaps) -> int:
        r1 = min(r0 + block_rings, scan.n_rings)
        basis = scan.ring_bases(spins[r0:r1])  # (B, 3, 3): rows s, u, v
        z_b = coef[2] @ basis  # (B, n, 3)
        pix = hp.vec2pix(nside, z_b[..., 0].ravel(), z_b[..., 1].ravel(), z_b[..., 2].ravel())
        tod = {}
        for b in bodies:
            v = views[b.name]
            g_svu = np.einsum("bij,bj->bi", basis, v.direction[r0:r1])  # body on (s, u, v)
            dots = (g_svu @ coef_flat).reshape(r1 - r0, 3, n)
            gain = pattern.gain_dircos(dots[:, 0], dots[:, 1], dots[:, 2])
            tod[b.name] = (b.temperature_k / norm) * v.solid_angle_sr[r0:r1, None] * gain
        acc.add(pix, tod)
        return r1 - r0

    n_workers = max(1, int(n_workers))
    starts = list(range(0, scan.n_rings, max(1, int(block_rings))))
    lock = threading.Lock()

    def worker(k: int) -> StraylightMaps:
        acc = StraylightMaps.empty(nside, names)
        for r0 in starts[k::n_workers]:
            done = run_block(r0, acc)
            if progress is not None:
                with lock:
                    progress(done)
        return acc

    with ThreadPoolExecutor(max_workers=n_workers) as pool:
        parts = list(pool.map(worker, range(n_workers)))
    result = parts[0]
    for part in parts[1:]:
        result.merge(part)
    return result
