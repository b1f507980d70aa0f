"""A TOD's off-beam samples as equal-shaped blocks for the noise likelihood.

A sample is off-beam when its planet direction lies further than ``radius`` from the
nominal beam centre (``x_star_nominal``, ``y_star_nominal``); only rings all of whose
samples are off-beam (and unflagged) are used, so that no planet signal enters. From
each such ring the same number ``n_phase`` of consecutive spin phases is taken; in
every-circle mode ``circles_per_block`` consecutive circles of one ring make a block
(the samples at in-circle times k T + p dt), in ring mode one ring is a block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beaminfer.errors import BeamInferError

#: Default off-beam radius in units of the true beam's sigma_+ (-60 dB of a Gaussian is
#: 5.3 sigma).
RADIUS_SIGMAS = 6.0


@dataclass(frozen=True)
class NoiseBlocks:
    """Equal-shaped blocks of off-beam samples and what the noise model needs."""

    values_mk: np.ndarray  # (n_blocks, m) samples, block-major
    time_s: np.ndarray  # (m,) the block's sample times relative to its first (s)
    n_circles: int  # circles averaged per sample (1 every-circle, N ring mode)
    period_s: float  # spin period T
    sample_rate_hz: float  # raw rate f_s
    f_min_hz: float  # lowest frequency modelled
    radius_rad: float
    n_rings: int

    def selection(self) -> dict:
        """The selection settings, JSON-able (``noise_<stem>.json``'s ``selection``)."""
        return {
            "method": "blocks",
            "radius_rad": self.radius_rad,
            "n_rings": self.n_rings,
            "block_samples": int(self.time_s.size),
            "n_circles_averaged": self.n_circles,
            "spin_period_s": self.period_s,
            "sample_rate_hz": self.sample_rate_hz,
            "f_min_hz": self.f_min_hz,
        }


#: Without a true beam: the radius in units of the prior's median sigma, widened by this
#: factor (the prior allows a wider beam than its median).
PRIOR_MARGIN = 1.5


def default_radius_rad(attrs, prior_sigma_arcmin: float | None = None) -> float:
    """The off-beam radius: 6 sigma_+ of a simulated Gaussian beam (direction cosines).

    Parameters
    ----------
    attrs : dict
        The TOD's attributes (``true_sigma_arcmin``, ``true_r`` of a simulation).
    prior_sigma_arcmin : float, optional
        For a TOD without a true beam (imported data): the priors' median beam sigma;
        the radius is then :data:`RADIUS_SIGMAS` x :data:`PRIOR_MARGIN` of it.

    Returns
    -------
    float
        The radius.

    Raises
    ------
    BeamInferError
        When neither a true beam nor a prior width is known.
    """
    if "true_sigma_arcmin" not in attrs:
        if prior_sigma_arcmin is None:
            raise BeamInferError(
                "this TOD names no Gaussian beam width: give the off-beam radius "
                "(beaminfer noise --radius-arcmin R)"
            )
        return RADIUS_SIGMAS * PRIOR_MARGIN * math.radians(prior_sigma_arcmin / 60.0)
    s_plus = attrs["true_sigma_arcmin"] * math.sqrt(attrs.get("true_r", 1.0))
    return RADIUS_SIGMAS * math.radians(s_plus / 60.0)


def _runs(t, dt):
    """Start indices and lengths of the runs of consecutive samples spaced by ``dt``."""
    brk = np.flatnonzero(np.abs(np.diff(t) - dt) > 0.01 * dt) + 1
    starts = np.r_[0, brk]
    return starts, np.diff(np.r_[starts, t.size])


def off_beam_blocks(
    ds, radius_rad: float | None = None, n_phase: int = 48, circles_per_block: int = 4
) -> NoiseBlocks:
    """Blocks of off-beam samples of one TOD Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        A TOD (``time_s``, ``ring``, ``circle``, ``spin_phase_rad``, ``x_t``, ``y_t``,
        ``total_mk``, ``flags``; attributes ``sample_rate_hz``, ``phase_step_rad``,
        ``spin_period_s``, ``sampling``, ``circles_per_ring``).
    radius_rad : float, optional
        Off-beam radius (direction cosines); default :func:`default_radius_rad`.
    n_phase : int
        Most consecutive spin phases per circle taken (fewer if no ring has that many).
    circles_per_block : int
        Every-circle mode: consecutive circles per block.

    Returns
    -------
    NoiseBlocks
        The blocks.

    Raises
    ------
    BeamInferError
        When no ring is wholly off-beam, or an attribute the model needs is missing.
    """
    a = ds.attrs
    for key in ("sample_rate_hz", "phase_step_rad", "spin_period_s", "sampling"):
        if key not in a:
            raise BeamInferError(f"the TOD has no {key!r} attribute, which the noise model needs")
    radius = default_radius_rad(a) if radius_rad is None else float(radius_rad)
    period = float(a["spin_period_s"])
    dt = a["phase_step_rad"] / (2.0 * math.pi) * period
    ring_mode = a["sampling"] == "ring"
    n_avg = int(a.get("noise_circles_averaged", a.get("circles_per_ring", 1))) if ring_mode else 1
    x, y = ds.x_t.values, ds.y_t.values
    far = np.hypot(x - a["x_star_nominal"], y - a["y_star_nominal"]) > radius
    good = far & (ds.flags.values == 0)
    ring = ds.ring.values
    circle = ds.circle.values if "circle" in ds else np.zeros(ring.size, int)
    t_all, v_all = ds.time_s.values, ds.total_mk.values
    rings = [r for r in np.unique(ring) if np.all(good[ring == r])]
    if not rings:
        raise BeamInferError("no ring of the TOD lies wholly outside the off-beam radius")
    pieces = []  # (ring, circle-major (C, n) values)
    for r in rings:
        sel = ring == r
        c, t, v = circle[sel], t_all[sel], v_all[sel]
        first = c == c.min()
        starts, lengths = _runs(t[first], dt)
        j = int(np.argmax(lengths))
        pieces.append((c, t, v, starts[j], lengths[j]))
    n0 = int(min(n_phase, min(p[4] for p in pieces)))
    if n0 < 4:
        raise BeamInferError("the off-beam arcs are shorter than 4 samples")
    k = 1 if ring_mode else int(circles_per_block)
    blocks = []
    for c, _t, v, s0, _ in pieces:
        circles = np.unique(c)
        per = np.array([v[c == ci][s0 : s0 + n0] for ci in circles])  # (C, n0)
        usable = (len(circles) // k) * k
        if usable:
            blocks.append(per[:usable].reshape(usable // k, k * n0))
    if not blocks:
        raise BeamInferError("too few circles per ring for one noise block")
    t_block = (np.arange(k)[:, None] * period + np.arange(n0)[None, :] * dt).ravel()
    span = float(t_all.max() - t_all.min()) + (n_avg - 1) * period
    f_min = float(a.get("noise_f_min_hz", 1.0 / max(span, 1.0 / a["sample_rate_hz"])))
    return NoiseBlocks(
        values_mk=np.concatenate(blocks),
        time_s=t_block,
        n_circles=n_avg,
        period_s=period,
        sample_rate_hz=float(a["sample_rate_hz"]),
        f_min_hz=f_min,
        radius_rad=radius,
        n_rings=len(rings),
    )
