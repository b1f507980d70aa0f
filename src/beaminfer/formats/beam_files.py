"""Beam harmonic coefficients and beam maps in the layouts healpy and the convolvers read.

``blm_*.fits``
    healpy's alm layout (what ``healpy.write_alm`` writes and ``healpy.read_alm``
    reads): one binary table per b_lm, columns ``INDEX`` = l^2 + l + m + 1 (int32),
    ``REAL``, ``IMAG`` (float64), m >= 0 only (b_l,-m = (-1)^m conj(b_lm) for a real
    beam), l = 0 ... LMAX, m = 0 ... MMAX. ``healpy.read_alm(path, hdu=k)`` returns the
    k-th in healpy's (lmax, mmax) ordering, index ``m (2 lmax + 1 - m) / 2 + l``.
    Headers: ``MAX-LPOL``, ``MAX-MPOL``, ``POLAR = F`` (intensity only), ``BLMNORM``
    (b_00 = 1/sqrt(4 pi): unit integral), ``PSI0`` (the beam frame's orientation),
    and the caller's provenance cards.
``beam_map_healpix.fits``
    A cut-sky HEALPix map in healpy's explicit-index layout (``healpy.read_map(path,
    partial=True)``; unseen outside): columns ``PIXEL``, ``SIGNAL``, RING ordering.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_atomic


class BeamFileError(BeamInferError):
    """A beam file is missing, unreadable or not in the expected layout."""


def _alm_table(alm: np.ndarray, lmax: int, mmax: int, name: str, cards):
    from astropy.io import fits

    alm = np.asarray(alm, dtype=np.complex128)
    nalm = (mmax + 1) * (2 * lmax + 2 - mmax) // 2
    if alm.shape != (nalm,):
        raise BeamFileError(f"b_lm has shape {alm.shape}, expected ({nalm},) for {lmax}, {mmax}")
    m = np.concatenate([np.full(lmax + 1 - mm, mm) for mm in range(mmax + 1)])
    ell = np.concatenate([np.arange(mm, lmax + 1) for mm in range(mmax + 1)])
    index = (ell * ell + ell + m + 1).astype(np.int32)
    hdu = fits.BinTableHDU.from_columns(
        [
            fits.Column(name="INDEX", format="J", unit="l*l+l+m+1", array=index),
            fits.Column(name="REAL", format="D", array=alm.real),
            fits.Column(name="IMAG", format="D", array=alm.imag),
        ],
        name=name,
    )
    h = hdu.header
    h["MAX-LPOL"] = (lmax, "largest l")
    h["MAX-MPOL"] = (mmax, "largest m")
    h["POLAR"] = (False, "intensity only (no E, B b_lm)")
    h["BLMNORM"] = ("b_00 = 1/sqrt(4 pi)", "unit integral over the sphere")
    h["ORDERING"] = ("healpy", "INDEX = l^2+l+m+1, m >= 0 (healpy.read_alm)")
    for key, value, comment in cards:
        h[key] = (value, comment)
    return hdu


def write_alm_fits(
    path, alms, lmax: int, mmax: int, cards=(), names=None, hdu_cards=None, *, force=True
) -> Path:
    """Write b_lm arrays, one HDU each, in healpy's alm layout, atomically.

    Parameters
    ----------
    path : path-like
        The file.
    alms : sequence of numpy.ndarray
        complex b_lm in healpy ordering for (lmax, mmax).
    lmax, mmax : int
        Band limit and largest m.
    cards : sequence of (str, object, str)
        Header cards (key, value, comment) for every HDU.
    names : sequence of str, optional
        The extension names (default ``BLM1``, ``BLM2`` ...).
    hdu_cards : sequence of sequences of (str, object, str), optional
        Further cards per HDU (one sequence per b_lm).
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    from astropy.io import fits

    alms = list(alms)
    if not alms:
        raise BeamFileError("no b_lm to write")
    names = [f"BLM{k + 1}" for k in range(len(alms))] if names is None else list(names)
    extra = [()] * len(alms) if hdu_cards is None else list(hdu_cards)
    hdul = fits.HDUList([fits.PrimaryHDU()])
    for alm, name, more in zip(alms, names, extra, strict=True):
        hdul.append(_alm_table(alm, int(lmax), int(mmax), name, [*cards, *more]))
    return write_atomic(path, lambda p: hdul.writeto(p, overwrite=True), force=force)


def write_partial_healpix(path, nside: int, pixels, values, cards=(), *, force=True) -> Path:
    """Write a cut-sky HEALPix map (RING) in healpy's explicit-index layout, atomically.

    Parameters
    ----------
    path : path-like
        The file.
    nside : int
        HEALPix resolution.
    pixels : array_like of int
        RING pixel indices.
    values : array_like of float
        The map at those pixels.
    cards : sequence of (str, object, str)
        Further header cards.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``; ``healpy.read_map(path, partial=True)`` reads it (UNSEEN elsewhere).
    """
    from astropy.io import fits

    pix = np.asarray(pixels, dtype=np.int64)
    val = np.asarray(values, dtype=np.float64)
    if pix.shape != val.shape or pix.ndim != 1:
        raise BeamFileError(f"pixels {pix.shape} and values {val.shape} must be 1-D alike")
    hdu = fits.BinTableHDU.from_columns(
        [
            fits.Column(name="PIXEL", format="K", array=pix),
            fits.Column(name="SIGNAL", format="D", array=val),
        ],
        name="BEAMMAP",
    )
    h = hdu.header
    h["PIXTYPE"] = ("HEALPIX", "HEALPIX pixelisation")
    h["ORDERING"] = ("RING", "pixel ordering scheme")
    h["NSIDE"] = (int(nside), "resolution parameter")
    h["INDXSCHM"] = ("EXPLICIT", "indexing: IMPLICIT or EXPLICIT")
    h["OBJECT"] = ("PARTIAL", "sky coverage: the disc about the beam axis")
    h["BEAMFRM"] = (True, "beam frame: the beam axis at the pole")
    for key, value, comment in cards:
        h[key] = (value, comment)
    hdul = fits.HDUList([fits.PrimaryHDU(), hdu])
    return write_atomic(path, lambda p: hdul.writeto(p, overwrite=True), force=force)
