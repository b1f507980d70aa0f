"""A beam family bound to one model kind: its natural parameters, their priors, its order.

The first of the three parts a :class:`~beaminfer.infer.models.BeamModel` composes (the
way tinygp composes a kernel, a noise model and a solver): the beam family (here), the
pointing/smearing transform (:mod:`beaminfer.infer.pointing`) and the noise likelihood
(:mod:`beaminfer.infer.likelihood`). The family knows its kind (through
:mod:`beaminfer.beams.registry`), the names of its natural parameters (the Gaussian's
of :mod:`beaminfer.beams.gaussian`, then the Gauss-Hermite coefficients of
:mod:`beaminfer.beams.shapelets` and the wing amplitudes of :mod:`beaminfer.beams.wings`)
and their Gaussian priors; its response is the family's own
(:func:`beaminfer.infer.physics.transit_model` evaluates it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from beaminfer.beams import gaussian, registry, shapelets, wings
from beaminfer.constants import RAD_PER_ARCMIN


@dataclass(frozen=True)
class BeamFamily:
    """The beam part of a model: a model kind's parameters and priors.

    Parameters
    ----------
    kind : str
        A model kind of :data:`beaminfer.beams.registry.KINDS`.
    """

    kind: str

    @property
    def names(self) -> tuple[str, ...]:
        """The natural beam parameters, in the flat vector's order."""
        if self.kind == "circular":
            return gaussian.CIRCULAR_PARAMETER_NAMES
        if self.kind == "elliptical":
            return gaussian.PARAMETER_NAMES
        return gaussian.PARAMETER_NAMES + shapelets.shape_names(self.kind)

    @property
    def order(self) -> int:
        """The Gauss-Hermite order n of a ``hermite<n>`` kind; 0 for a Gaussian one."""
        return registry.order_of(self.kind)

    def prior(self, priors, x_star_nominal: float, y_star_nominal: float) -> tuple[dict, dict]:
        """Means and sds of the Gaussian priors of the beam's natural parameters.

        Parameters
        ----------
        priors : beaminfer.config.scenario.Priors
            The scenario's ``[priors]``.
        x_star_nominal, y_star_nominal : float
            The TODs' nominal beam centre (the centroid offsets are from it; a NaN
            ``priors.centroid_x_star``/``y_star`` centres the prior there).

        Returns
        -------
        tuple of dict
            (mean, sd): the Gaussian part's five parameters (also for the circular kind,
            which samples the first three), then the Gauss-Hermite coefficients (sd
            shrinking with the order) and the standardised wing amplitudes (N(0, 1)).
        """
        p = priors
        cx = p.centroid_x_star if math.isfinite(p.centroid_x_star) else x_star_nominal
        cy = p.centroid_y_star if math.isfinite(p.centroid_y_star) else y_star_nominal
        mean = {
            "dx_arcmin": (cx - x_star_nominal) / RAD_PER_ARCMIN,
            "dy_arcmin": (cy - y_star_nominal) / RAD_PER_ARCMIN,
            "log_sigma": math.log(p.sigma_median_arcmin),
            "g1": 0.0,
            "g2": 0.0,
        }
        sd = {
            "dx_arcmin": p.centroid_sd_arcmin,
            "dy_arcmin": p.centroid_sd_arcmin,
            "log_sigma": p.sigma_log_sd,
            "g1": p.ln_r_sd,
            "g2": p.ln_r_sd,
        }
        for name in shapelets.coefficient_names(self.order):
            mean[name] = 0.0
            sd[name] = shapelets.prior_sd(name)
        for name in wings.names_in(self.names):
            mean[name] = 0.0
            sd[name] = 1.0
        return mean, sd
