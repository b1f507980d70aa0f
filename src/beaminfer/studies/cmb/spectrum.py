"""CMB temperature power spectra: the shipped standard-CDM table and user files.

The shipped table ``beaminfer/data/cmb_cl_scdm.txt`` is the standard CDM model
(Omega_m = 1, Omega_b = 0.05, h = 0.5, n_s = 1, no reionisation) computed with
CAMB by ``scripts/make_cmb_cl.py`` and COBE-DMR normalised to
Q_rms-PS|n=1 = 18 uK (Bennett et al. 1996); see that script and
docs/cmb_convolution.md.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError

#: Name of the shipped spectrum in ``beaminfer/data``.
SCDM_TABLE = "cmb_cl_scdm.txt"

_UNIT_TO_UK2 = {"uK": 1.0, "K": 1.0e12, "mK": 1.0e6}


class SpectrumError(BeamInferError):
    """A power-spectrum file is missing, malformed or holds unphysical values."""


def default_cl_path() -> Path:
    """Path of the shipped standard-CDM, COBE-normalised spectrum table."""
    return Path(str(resources.files("beaminfer") / "data" / SCDM_TABLE))


def load_cl(
    path: str | os.PathLike | None = None,
    *,
    column: int = 1,
    kind: str = "cl",
    unit: str = "uK",
) -> np.ndarray:
    """Load a temperature power spectrum C_l in uK^2, indexed by l from 0.

    Parameters
    ----------
    path : path-like, optional
        A whitespace-separated text table (``#`` comments) whose first column is
        the multipole l (integers, increasing by one, starting at 0, 1 or 2) and
        whose ``column`` holds the spectrum. Default: the shipped sCDM table.
    column : int
        Zero-based column of the TT spectrum (CAMB's ``*_scalCls.dat`` files:
        1, with ``kind="dl"``).
    kind : {"cl", "dl"}
        Whether the column holds C_l or D_l = l (l + 1) C_l / (2 pi).
    unit : {"uK", "mK", "K"}
        Temperature unit of the file (the spectrum is in unit squared).

    Returns
    -------
    numpy.ndarray
        ``cl[l]`` in uK^2 for l = 0..lmax; multipoles below the file's first one
        are zero.

    Raises
    ------
    SpectrumError
        If the file is missing or unreadable, or the values are not finite,
        negative, or the multipoles are not consecutive integers.
    """
    if kind not in ("cl", "dl"):
        raise SpectrumError(f"spectrum kind must be 'cl' or 'dl', not {kind!r}")
    if unit not in _UNIT_TO_UK2:
        raise SpectrumError(f"spectrum unit must be one of {sorted(_UNIT_TO_UK2)}, not {unit!r}")
    p = default_cl_path() if path is None else Path(path)
    if not p.is_file():
        raise SpectrumError(f"power-spectrum file not found: {p}")
    try:
        table = np.loadtxt(p, comments="#", ndmin=2, dtype=np.float64)
    except ValueError as exc:
        raise SpectrumError(f"power-spectrum file {p} is not a numeric table: {exc}") from None
    if table.shape[0] < 3:
        raise SpectrumError(f"power-spectrum file {p} has {table.shape[0]} rows; need >= 3")
    if not 1 <= column < table.shape[1]:
        raise SpectrumError(
            f"power-spectrum file {p}: column {column} requested but the table has "
            f"{table.shape[1]} columns (column 0 must be the multipole l)"
        )
    ell = table[:, 0]
    if not np.all(np.isfinite(table[:, [0, column]])):
        raise SpectrumError(f"power-spectrum file {p} holds NaN or infinite values")
    if np.any(ell != np.round(ell)) or ell[0] not in (0.0, 1.0, 2.0):
        raise SpectrumError(
            f"power-spectrum file {p}: column 0 must hold integer multipoles starting at 0, 1 "
            f"or 2 (found first l = {ell[0]:g})"
        )
    if np.any(np.diff(ell) != 1.0):
        bad = int(np.argmax(np.diff(ell) != 1.0))
        raise SpectrumError(
            f"power-spectrum file {p}: multipoles must increase by one; l jumps from "
            f"{ell[bad]:g} to {ell[bad + 1]:g}"
        )
    values = table[:, column] * _UNIT_TO_UK2[unit]
    if np.any(values < 0.0):
        bad = int(np.argmax(values < 0.0))
        raise SpectrumError(f"power-spectrum file {p}: negative spectrum at l = {ell[bad]:g}")
    l0 = int(ell[0])
    lmax = int(ell[-1])
    cl = np.zeros(lmax + 1)
    if kind == "dl":
        ells = ell.astype(np.int64)
        pos = ells > 0
        cl[ells[pos]] = values[pos] * 2.0 * np.pi / (ell[pos] * (ell[pos] + 1.0))
    else:
        cl[l0:] = values
    return cl


def dl_from_cl(cl: np.ndarray) -> np.ndarray:
    """D_l = l (l + 1) C_l / (2 pi) for ``cl`` indexed by l from 0."""
    cl = np.asarray(cl, dtype=np.float64)
    ell = np.arange(cl.size, dtype=np.float64)
    return ell * (ell + 1.0) * cl / (2.0 * np.pi)


def sky_rms_uk(cl: np.ndarray, bl: np.ndarray | None = None, lmin: int = 2) -> float:
    """Expected rms of a sky with spectrum ``cl`` (uK^2), optionally times a beam window ``bl``.

    sigma^2 = sum_{l >= lmin} (2l + 1) / (4 pi) C_l B_l^2.
    """
    cl = np.asarray(cl, dtype=np.float64)
    ell = np.arange(cl.size, dtype=np.float64)
    w = np.ones_like(cl) if bl is None else np.asarray(bl, dtype=np.float64)[: cl.size] ** 2
    sel = ell >= lmin
    return float(np.sqrt(np.sum((2.0 * ell[sel] + 1.0) / (4.0 * np.pi) * cl[sel] * w[sel])))
