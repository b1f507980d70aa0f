"""Signal units of external TOD and their conversion to the TOD's mK (Rayleigh-Jeans).

The planet's signal is a small temperature difference, so a thermodynamic (CMB)
temperature converts to antenna (Rayleigh-Jeans) temperature by the derivative of the
Planck law at the CMB temperature: dT_RJ / dT_CMB = x^2 e^x / (e^x - 1)^2,
x = h nu / (k T_CMB).
"""

from __future__ import annotations

import math

from beaminfer.errors import BeamInferError

#: CMB monopole temperature (K), Fixsen (2009).
T_CMB_K = 2.7255
#: Planck constant over Boltzmann constant (K s).
H_OVER_K_K_S = 6.62607015e-34 / 1.380649e-23

#: Accepted units and their factor to mK_RJ (K_CMB also needs the frequency).
UNITS = {"mK_RJ": 1.0, "K_RJ": 1e3, "uK_RJ": 1e-3, "K_CMB": None, "mK_CMB": None, "uK_CMB": None}
_CMB_SCALE = {"K_CMB": 1e3, "mK_CMB": 1.0, "uK_CMB": 1e-3}


def cmb_to_rj(frequency_ghz: float) -> float:
    """dT_RJ / dT_CMB at a frequency (GHz): x^2 e^x / (e^x - 1)^2."""
    x = H_OVER_K_K_S * frequency_ghz * 1e9 / T_CMB_K
    return x * x * math.exp(x) / math.expm1(x) ** 2


def to_mk_rj_factor(unit: str, frequency_ghz: float | None, where: str) -> float:
    """The factor that turns values in ``unit`` into mK_RJ.

    Parameters
    ----------
    unit : str
        One of :data:`UNITS`.
    frequency_ghz : float or None
        The detector's frequency, needed for the CMB units.
    where : str
        The input's name, for messages.

    Raises
    ------
    BeamInferError
        An unknown unit, or a CMB unit without a positive frequency.
    """
    if unit not in UNITS:
        raise BeamInferError(f"{where}: signal unit {unit!r} is not one of {', '.join(UNITS)}")
    if UNITS[unit] is not None:
        return float(UNITS[unit])
    if frequency_ghz is None or not frequency_ghz > 0:
        raise BeamInferError(
            f"{where}: signal unit {unit} needs the detector frequency (frequency_ghz) to "
            "convert to K_RJ"
        )
    return _CMB_SCALE[unit] * cmb_to_rj(float(frequency_ghz))
