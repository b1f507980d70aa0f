"""The pointing/smearing transform of a beam model: per-ring spin-axis offsets, smearing.

The second of the three parts a :class:`~beaminfer.infer.models.BeamModel` composes
(the beam family, :mod:`beaminfer.beams.family`; this transform; the noise likelihood,
:mod:`beaminfer.infer.likelihood`). With ``pointing`` each ring of each transit gets a
hierarchical spin-axis offset ``offset_<i>`` (n_rings, 2) ~ N(0, pointing_scale_arcmin),
applied through the TOD's pointing Jacobian; with ``smearing`` the beam is averaged over
each sample's rotation at ``smear_nodes_n`` nodes
(:func:`beaminfer.infer.physics.transit_model` applies both).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpyro
import numpyro.distributions as dist

from beaminfer.constants import RAD_PER_ARCMIN


@dataclass(frozen=True)
class PointingTransform:
    """Which pointing offsets and smearing the model applies to the beam.

    Parameters
    ----------
    pointing : bool
        Fit per-ring spin-axis offsets (hierarchical pointing model).
    smearing : bool
        Average the beam over each sample's rotation.
    smear_nodes_n : int
        Nodes of the smearing average.
    scale_arcmin : float
        Prior sd of each offset component (``priors.pointing_scale_arcmin``).
    """

    pointing: bool = False
    smearing: bool = False
    smear_nodes_n: int = 5
    scale_arcmin: float = 1.0

    def require(self, transits) -> None:
        """Refuse a transit without the arrays the options need (``TransitData.require``)."""
        for t in transits:
            for option in ("pointing", "smearing"):
                if getattr(self, option):
                    t.require(option)

    @property
    def smear_nodes(self):
        """Fractions of a sample averaged over with smearing (None without)."""
        if not self.smearing:
            return None
        n = self.smear_nodes_n
        return tuple((k + 0.5) / n - 0.5 for k in range(n))

    def layout(self, transits) -> list[tuple[str, tuple[int, ...]]]:
        """(name, shape) of the offsets in the flat vector (empty without pointing)."""
        if not self.pointing:
            return []
        return [(f"offset_{i}", (t.n_rings, 2)) for i, t in enumerate(transits)]

    def prior(self, shape) -> tuple[np.ndarray, np.ndarray]:
        """(mean, sd) of one transit's offsets, of ``shape`` (n_rings, 2)."""
        return np.zeros(shape), np.full(shape, self.scale_arcmin)

    def offsets(self, params: dict, i: int):
        """Transit ``i``'s offsets in radians of a dict of natural parameters, or None."""
        return params[f"offset_{i}"] * RAD_PER_ARCMIN if self.pointing else None

    def sample_offsets(self, i: int, n_rings: int):
        """The NumPyro site of transit ``i``'s offsets (radians), or None without pointing."""
        if not self.pointing:
            return None
        off = numpyro.sample(
            f"offset_{i}",
            dist.Normal(0.0, self.scale_arcmin).expand([n_rings, 2]).to_event(2),
        )
        return off * RAD_PER_ARCMIN
