"""Gaussian CMB sky realisations in harmonic space."""

from __future__ import annotations

import numpy as np

from beaminfer.errors import BeamInferError


def nalm(lmax: int, mmax: int) -> int:
    """Number of a_lm (m >= 0) in healpy ordering for given lmax, mmax."""
    return ((mmax + 1) * (mmax + 2)) // 2 + (mmax + 1) * (lmax - mmax)


def realise_sky_alm(cl: np.ndarray, lmax: int, seed: int) -> np.ndarray:
    """Draw a Gaussian, statistically isotropic sky with power spectrum ``cl``.

    Same recipe as ``healpy.synalm`` (a_l0 = sqrt(C_l) g, a_lm = sqrt(C_l / 2)
    (g1 + i g2) for m > 0, g standard normal), but drawn from a local
    ``numpy.random.default_rng(seed)`` instead of numpy's global legacy state,
    and in order of increasing l (for each l: g for m = 0, then g1, g2 for
    m = 1..l). So a seed gives the same sky whatever else the process draws,
    and the same a_lm for every l <= lmax whatever lmax is asked (a
    realisation at a higher lmax only adds smaller scales).

    Parameters
    ----------
    cl : array_like
        C_l in uK^2 indexed by l from 0 (see :func:`beaminfer.studies.cmb.spectrum.load_cl`).
    lmax : int
        Band limit of the realisation; ``cl`` must reach it.
    seed : int
        Seed of the random generator (recorded by callers in their outputs).

    Returns
    -------
    numpy.ndarray
        complex128 a_lm in uK, healpy ordering, mmax = lmax.
    """
    cl = np.asarray(cl, dtype=np.float64)
    if cl.ndim != 1:
        raise BeamInferError(f"cl must be one-dimensional, got shape {cl.shape}")
    lmax = int(lmax)
    if lmax < 0:
        raise BeamInferError(f"lmax must be >= 0, got {lmax}")
    if cl.size < lmax + 1:
        raise BeamInferError(f"the spectrum reaches l = {cl.size - 1} but lmax = {lmax} was asked")
    if not np.all(np.isfinite(cl[: lmax + 1])) or np.any(cl[: lmax + 1] < 0):
        raise BeamInferError("cl must be finite and non-negative up to lmax")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise BeamInferError(f"seed must be an integer, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    g = rng.standard_normal((lmax + 1) ** 2)
    m = np.concatenate([np.full(lmax + 1 - mm, mm) for mm in range(lmax + 1)])
    ell = np.concatenate([np.arange(mm, lmax + 1) for mm in range(lmax + 1)])
    # position of (l, m) in the l-ordered draw: block l starts at l^2.
    re_idx = np.where(m == 0, ell * ell, ell * ell + 2 * m - 1)
    im_idx = ell * ell + 2 * m
    amp = np.sqrt(cl[ell])
    alm = np.where(m == 0, amp * g[re_idx], amp * np.sqrt(0.5) * (g[re_idx] + 1j * g[im_idx]))
    return alm.astype(np.complex128)
