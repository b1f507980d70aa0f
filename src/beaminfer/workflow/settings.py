"""What ``beaminfer run`` is asked to do, and the scenario it runs by default."""

from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files

from beaminfer.constants import NUTS_CHAINS, NUTS_DRAWS, NUTS_WARMUP
from beaminfer.errors import BeamInferError
from beaminfer.formats.products import product_stem

#: The default scenario, shipped as package data (models/ holds the user-facing copy).
DEFAULT_SCENARIO_NAME = "paper_jupiter1_elliptical.toml"


def default_scenario():
    """The package's copy of the default scenario (paper Jupiter I, elliptical beam).

    Returns
    -------
    importlib.resources.abc.Traversable
        The file in the installed package (a plain path for any non-zipped install).
    """
    return files("beaminfer").joinpath("data", "scenarios", DEFAULT_SCENARIO_NAME)


class SettingError(BeamInferError):
    """A run or sampler setting is out of range; names the setting as the library calls it.

    Parameters
    ----------
    setting : str
        The parameter's name (``chains``, ``sim_seed``, ...).
    lowest : int
        The least value allowed.
    value : int
        The value given.
    """

    def __init__(self, setting: str, lowest: int, value):
        self.setting, self.lowest, self.value = setting, lowest, value
        super().__init__(self.message(setting))

    def message(self, name: str) -> str:
        """The error text naming the setting as ``name`` (a command-line flag, say).

        Parameters
        ----------
        name : str
            What to call the setting.

        Returns
        -------
        str
            ``"<name> must be >= <lowest>, got <value>"``.
        """
        return f"{name} must be >= {self.lowest}, got {self.value}"


def require_at_least(**bounds) -> None:
    """Raise :class:`SettingError` for the first setting below its least value.

    Parameters
    ----------
    **bounds : tuple of (int, int)
        ``name=(value, lowest)``, checked in order.
    """
    for name, (value, lowest) in bounds.items():
        if value < lowest:
            raise SettingError(name, lowest, value)


@dataclass
class RunSettings:
    """What ``beaminfer run`` was asked to do (recorded in the manifest).

    Parameters
    ----------
    scenario : str or None
        The scenario file; None runs :func:`default_scenario`.
    model : {"elliptical", "circular", "hermite<n>", "hermite<n>w", "auto"}
        The beam model; ``auto`` fits the sequence elliptical, hermite3, ... and keeps
        the one PSIS-LOO prefers (:mod:`beaminfer.workflow.select`).
    pointing, smearing : bool
        Model per-ring pointing offsets, rotation smearing.
    chains, draws, warmup, seed : int
        NUTS settings (``seed`` also seeds the posterior predictive check).
    sim_seed : int or None
        The simulation's seed; None takes the scenario's.
    noise : {"auto", "white", "correlated"}
        The likelihood's noise model; ``auto``: correlated where f_knee > 0.
    order_cap : int
        ``auto``: the highest Gauss-Hermite order tried.
    """

    scenario: str | None = None
    model: str = "elliptical"
    pointing: bool = False
    smearing: bool = False
    chains: int = NUTS_CHAINS
    draws: int = NUTS_DRAWS
    warmup: int = NUTS_WARMUP
    seed: int = 0
    sim_seed: int | None = None
    noise: str = "auto"
    order_cap: int = 8

    def __post_init__(self):
        if self.scenario is None:
            self.scenario = str(default_scenario())
        if self.sim_seed is not None:
            require_at_least(sim_seed=(self.sim_seed, 0))
        if self.noise not in ("auto", "white", "correlated"):
            raise BeamInferError(f"noise must be auto, white or correlated, got {self.noise!r}")
        if not 3 <= self.order_cap <= 8:
            raise BeamInferError(f"order_cap must be in 3..8, got {self.order_cap}")

    @property
    def stem(self) -> str:
        """The name stem of the run's fit products (:func:`product_stem`)."""
        return product_stem(self.model, self.pointing, self.smearing)
