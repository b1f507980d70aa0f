"""The common in-memory form of an external TOD, whatever format it came from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ExternalTOD:
    """One detector's time-ordered data, in beaminfer's frame, time scale and unit.

    Attributes
    ----------
    source : str
        The input file, for messages.
    detector : str
        The detector's name.
    jd_tdb : numpy.ndarray, shape (n,)
        TDB Julian dates of the samples, increasing.
    jd_epoch_tdb : float
        TDB Julian date of the file's time origin (the output's mission start).
    time_s : numpy.ndarray, shape (n,)
        The file's own times: seconds since its epoch (the output's ``time_s``).
    quat : numpy.ndarray, shape (n, 4)
        Detector-to-ecliptic quaternions (scalar last): the columns of R(q) are the
        detector frame's x_T, y_T, z_T in the J2000 mean ecliptic.
    signal_mk : numpy.ndarray, shape (n,)
        Calibrated signal, mK (Rayleigh-Jeans).
    flags : numpy.ndarray, shape (n,)
        0 = good.
    noise_sigma_mk : float
        White-noise rms per sample, mK_RJ.
    beam_centre : tuple of float
        The nominal beam centre (x*, y*) in the detector frame (0, 0 when the quaternions
        are the detector's own line of sight).
    sc_pos_km : numpy.ndarray or None, shape (n, 3) or (m, 3)
        Barycentric ecliptic spacecraft positions; None: beaminfer's L2 model.
    sc_jd_tdb : numpy.ndarray or None, shape (m,)
        The times of ``sc_pos_km`` when they are not the samples' (linear between them).
    ring : numpy.ndarray or None, shape (n,)
        Repointing-period index, when the scanning has rings.
    spin_axis : numpy.ndarray or None, shape (n, 3)
        The ring's spin axis (ecliptic), when the scanning has rings.
    light_time, aberration : bool
        How the planet's apparent direction is computed.
    sample_rate_hz : float
        Nominal sampling rate.
    provenance : dict
        The ``import_*`` attributes written into every output TOD.
    time_epoch : str or float or None
        The file's epoch as it states it (ISO text or MJD), in ``time_scale``.
    time_scale : str
        The scale of ``time_epoch`` (TDB, TT, TAI, UTC).
    fwhm_arcmin : float
        The detector's nominal beam FWHM when the file states it, else 0.
    """

    source: str
    detector: str
    jd_tdb: np.ndarray
    jd_epoch_tdb: float
    time_s: np.ndarray
    quat: np.ndarray
    signal_mk: np.ndarray
    flags: np.ndarray
    noise_sigma_mk: float
    beam_centre: tuple[float, float] = (0.0, 0.0)
    sc_pos_km: np.ndarray | None = None
    sc_jd_tdb: np.ndarray | None = None
    ring: np.ndarray | None = None
    spin_axis: np.ndarray | None = None
    light_time: bool = True
    aberration: bool = True
    sample_rate_hz: float = 0.0
    provenance: dict = field(default_factory=dict)
    time_epoch: str | float | None = None
    time_scale: str = "TDB"
    fwhm_arcmin: float = 0.0

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.jd_tdb.size
