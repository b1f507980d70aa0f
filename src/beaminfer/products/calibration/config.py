"""What fixes a validation ensemble: :class:`EnsembleConfig`, the modes, the intervals."""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

from beaminfer.beams import registry
from beaminfer.constants import R_HAT_MAX
from beaminfer.errors import BeamInferError
from beaminfer.infer.params import BEAM_NAMES, GAUSSIAN_NAMES

MODES = ("sbc", "coverage")
#: the likelihood's noise models (``--noise``)
NOISE_CHOICES = ("auto", "white", "correlated")
#: central posterior intervals whose coverage is counted
INTERVALS = (0.50, 0.68, 0.95)


@dataclass(frozen=True)
class EnsembleConfig:
    """Everything that fixes an ensemble (its hash names the ensemble on disk).

    Parameters
    ----------
    scenario_toml : str
        The scenario's text.
    mode : {"sbc", "coverage"}
        Draw the truth from the prior, or keep the scenario's beam and brightness.
    model : {"elliptical", "circular", "hermite<n>"}
        The beam model fitted (``hermite<n>``: the beam shape fixed at the model's
        pseudo-truth, :mod:`~beaminfer.workflow.validate.hermite_truth`).
    n_sims : int
        Number of simulations.
    planet : str
        Target planet; "" the scenario's first.
    transit : int
        Transit number; 0 the scenario's first target transit.
    chains, draws, warmup : int
        NUTS settings of each simulation.
    n_ranks : int
        L, thinned draws per simulation; ranks lie in 0..L.
    seed : int
        Ensemble seed: every simulation's truth, noise and sampler seed derive from it.
    noise_scale_in_likelihood : float
        Factor on the likelihood's noise sigma (!= 1: a deliberately miscalibrated model).
    r_hat_max, ess_min : float
        A simulation's convergence bar (short chains: a lower ESS than a ``sample`` run's).
    noise : {"auto", "white", "correlated"}
        The likelihood's noise model; ``auto``: correlated where the scenario's f_knee > 0
        (docs/noise.md). Left out of :meth:`digest` when ``auto``, so that the ensembles
        made before it existed keep their names.
    """

    scenario_toml: str
    mode: str = "sbc"
    model: str = "elliptical"
    n_sims: int = 200
    planet: str = ""
    transit: int = 0
    chains: int = 2
    draws: int = 500
    warmup: int = 300
    n_ranks: int = 99
    seed: int = 0
    noise_scale_in_likelihood: float = 1.0
    r_hat_max: float = R_HAT_MAX
    ess_min: float = 100.0
    noise: str = "auto"

    def __post_init__(self):
        if self.mode not in MODES:
            raise BeamInferError(f"--mode must be one of {MODES}, got {self.mode!r}")
        if self.model not in registry.choices(wings=False):
            raise BeamInferError(
                f"--model must be one of {', '.join(registry.choices(wings=False))}, "
                f"got {self.model!r}"
            )
        for name, lo in (("n_sims", 1), ("chains", 1), ("draws", 10), ("warmup", 10)):
            if getattr(self, name) < lo:
                raise BeamInferError(f"{name} must be >= {lo}, got {getattr(self, name)}")
        if not 1 <= self.n_ranks <= self.chains * self.draws:
            raise BeamInferError(
                f"n_ranks must lie in [1, chains*draws = {self.chains * self.draws}], "
                f"got {self.n_ranks}"
            )
        if not self.noise_scale_in_likelihood > 0:
            raise BeamInferError("noise_scale_in_likelihood must be > 0")
        if self.noise not in NOISE_CHOICES:
            raise BeamInferError(f"--noise must be one of {NOISE_CHOICES}, got {self.noise!r}")

    def digest(self) -> str:
        """Short hash of what fixes each simulation (all but ``n_sims``: an ensemble can grow).

        Returns
        -------
        str
            16 hex digits; results of another ensemble are never mixed in.
        """
        fields = dataclasses.asdict(self)
        if fields["noise"] == "auto":
            del fields["noise"]
        text = repr(sorted((k, v) for k, v in fields.items() if k != "n_sims"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        """The fields, JSON-able."""
        return dataclasses.asdict(self)


def param_names(model: str) -> tuple[str, ...]:
    """Natural parameters that are ranked (one transit: one ``log_r_k``).

    Parameters
    ----------
    model : {"elliptical", "circular", "hermite<n>"}
        The beam model.

    Returns
    -------
    tuple of str
        Its natural beam parameters and ``log_r_k``; for a ``hermite<n>`` model the
        Gaussian part's (its coefficients are the fixed beam shape, not ranked).
    """
    if registry.order_of(model):
        return (*GAUSSIAN_NAMES, "log_r_k")
    return (*BEAM_NAMES[model], "log_r_k")
