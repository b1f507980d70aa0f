"""TOD of a sky seen through an asymmetric beam, by harmonic-space total convolution (ducc0).

Pointing convention
-------------------
A sample is the triple (theta, phi, psi) of the beam frame on the sky:
(theta, phi) the colatitude and longitude of the beam axis z_B, and psi the
orientation of the beam's x_B axis, measured at the beam axis from the local
meridian direction e_theta (towards increasing theta, i.e. south) towards
e_phi (east):

    x_B = cos(psi) e_theta + sin(psi) e_phi.

The beam seen at that sample is the beam-frame pattern moved by the rotation
R = R_z(phi) R_y(theta) R_z(psi), the convention of ``ducc0.totalconvolve``
(checked in tests/studies/test_cmb_convolve.py against a direct real-space sum). The
TOD value is the integral of sky times that beam over the sphere, with the
beam normalised to unit integral (see :mod:`beaminfer.beams.harmonics`).
"""

from __future__ import annotations

import ducc0
import numpy as np

from beaminfer.beams.harmonics import beam_frame_basis
from beaminfer.errors import BeamInferError
from beaminfer.studies.cmb.sky import nalm


def _unit_rows(name: str, v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise BeamInferError(f"{name} must have shape (N, 3), got {v.shape}")
    norm = np.linalg.norm(v, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(np.abs(norm - 1.0) > 1e-6):
        raise BeamInferError(f"{name} must hold unit vectors")
    return v


def pointing_angles(z_b, x_b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(theta, phi, psi) of beam frames with axis ``z_b`` and x axis ``x_b`` (both (N, 3)).

    ``x_b`` need only be not parallel to ``z_b``; its component along ``z_b``
    is ignored.
    """
    z_b = _unit_rows("z_b", z_b)
    x_b = np.asarray(x_b, dtype=np.float64)
    if x_b.shape != z_b.shape:
        raise BeamInferError(f"x_b must have the shape of z_b {z_b.shape}, got {x_b.shape}")
    theta = np.arccos(np.clip(z_b[:, 2], -1.0, 1.0))
    phi = np.mod(np.arctan2(z_b[:, 1], z_b[:, 0]), 2.0 * np.pi)
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    e_theta = np.column_stack([ct * cp, ct * sp, -st])
    e_phi = np.column_stack([-sp, cp, np.zeros_like(sp)])
    psi = np.arctan2(np.sum(x_b * e_phi, axis=1), np.sum(x_b * e_theta, axis=1))
    return theta, phi, np.mod(psi, 2.0 * np.pi)


def beam_pointing(
    x_t, y_t, z_t, x0: float = 0.0, y0: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(theta, phi, psi) of the beam centred at (x0, y0), from the telescope frames of samples.

    Parameters
    ----------
    x_t, y_t, z_t : array_like, shape (N, 3)
        Telescope axes (``docs/conventions``: z_T = boresight, x_T towards the
        spin axis) of each sample, as unit vectors in the sky frame.
    x0, y0 : float
        Direction cosines of the beam centre in the telescope frame (the
        30 GHz beam: -5.76035e-2, 7.91971e-2).

    Returns
    -------
    theta, phi, psi : numpy.ndarray
        The beam frame of :func:`beaminfer.beams.harmonics.beam_frame_basis` on the sky.
    """
    x_t = _unit_rows("x_t", x_t)
    y_t = _unit_rows("y_t", y_t)
    z_t = _unit_rows("z_t", z_t)
    if not (x_t.shape == y_t.shape == z_t.shape):
        raise BeamInferError("x_t, y_t, z_t must have the same shape")
    basis = beam_frame_basis(x0, y0)
    axes = np.stack([x_t, y_t, z_t], axis=1)  # (N, 3 telescope axes, 3 sky comps)
    x_b = np.einsum("j,njk->nk", basis[0], axes)
    z_b = np.einsum("j,njk->nk", basis[2], axes)
    return pointing_angles(z_b, x_b)


def convolve_tod(
    sky_alm: np.ndarray,
    beam_alm: np.ndarray,
    lmax: int,
    mmax: int,
    theta,
    phi,
    psi,
    nthreads: int = 2,
    *,
    epsilon: float = 1e-7,
    ofactor: float | None = None,
) -> np.ndarray:
    """TOD of the sky ``sky_alm`` through the beam ``beam_alm`` at pointings (theta, phi, psi).

    Parameters
    ----------
    sky_alm : numpy.ndarray
        Sky a_lm (healpy ordering, lmax = mmax = ``lmax``), e.g. in uK.
    beam_alm : numpy.ndarray
        Beam b_lm for (``lmax``, ``mmax``), unit integral (:mod:`.beam_alm`).
    lmax, mmax : int
        Band limit and the beam's largest azimuthal order (totalconvolve's kmax).
    theta, phi, psi : array_like
        Beam-frame pointings in radians (convention in the module docstring).
    nthreads : int
        Threads for ducc0.
    epsilon : float
        Relative accuracy asked of the interpolation.
    ofactor : float, optional
        Oversampling of the interpolation grid; by default ducc0 chooses it
        for the number of pointings (faster than a fixed 1.5 for short TODs).

    Returns
    -------
    numpy.ndarray
        float64 TOD, in the sky's unit.
    """
    lmax, mmax = int(lmax), int(mmax)
    if lmax < 0 or not 0 <= mmax <= lmax:
        raise BeamInferError(f"need 0 <= mmax <= lmax, got lmax={lmax}, mmax={mmax}")
    slm = np.ascontiguousarray(sky_alm, dtype=np.complex128)
    blm = np.ascontiguousarray(beam_alm, dtype=np.complex128)
    if slm.shape != (nalm(lmax, lmax),):
        raise BeamInferError(
            f"sky_alm has {slm.size} coefficients; lmax={lmax} needs {nalm(lmax, lmax)} "
            "(truncate it with beaminfer.studies.cmb.convolve.truncate_alm)"
        )
    if blm.shape != (nalm(lmax, mmax),):
        raise BeamInferError(
            f"beam_alm has {blm.size} coefficients; (lmax={lmax}, mmax={mmax}) needs "
            f"{nalm(lmax, mmax)}"
        )
    if not (np.size(theta) == np.size(phi) == np.size(psi)):
        raise BeamInferError("theta, phi and psi must have the same length")
    ptg = np.column_stack([np.ravel(theta), np.ravel(phi), np.ravel(psi)]).astype(np.float64)
    if not np.all(np.isfinite(ptg)):
        raise BeamInferError("pointings must be finite")
    if np.any(ptg[:, 0] < 0.0) or np.any(ptg[:, 0] > np.pi):
        raise BeamInferError("theta must lie in [0, pi]")
    ptg[:, 1] = np.mod(ptg[:, 1], 2.0 * np.pi)
    ptg[:, 2] = np.mod(ptg[:, 2], 2.0 * np.pi)
    # m = 0 coefficients of real fields are real; ducc0 requires exactly zero imaginary parts.
    slm[: lmax + 1] = slm[: lmax + 1].real
    blm[: lmax + 1] = blm[: lmax + 1].real
    if ofactor is None:
        options = {"npoints": max(int(ptg.shape[0]), 1)}
    else:
        options = {"ofactor": float(ofactor)}
    inter = ducc0.totalconvolve.Interpolator(
        slm[None, :],
        blm[None, :],
        False,
        lmax,
        mmax,
        epsilon=float(epsilon),
        nthreads=int(nthreads),
        **options,
    )
    return np.asarray(inter.interpol(ptg)[0], dtype=np.float64)


def truncate_alm(alm: np.ndarray, lmax_in: int, lmax_out: int, mmax_out: int | None = None):
    """Copy of healpy-ordered ``alm`` (mmax = lmax_in) cut to (lmax_out, mmax_out)."""
    lmax_in, lmax_out = int(lmax_in), int(lmax_out)
    mmax_out = lmax_out if mmax_out is None else int(mmax_out)
    if not 0 <= mmax_out <= lmax_out <= lmax_in:
        raise BeamInferError(
            f"cannot cut alm of lmax {lmax_in} to lmax {lmax_out}, mmax {mmax_out}"
        )
    alm = np.asarray(alm)
    if alm.shape != (nalm(lmax_in, lmax_in),):
        raise BeamInferError(f"alm has {alm.size} coefficients, not those of lmax {lmax_in}")
    out = np.empty(nalm(lmax_out, mmax_out), dtype=alm.dtype)
    i_in = i_out = 0
    for m in range(mmax_out + 1):
        n = lmax_out + 1 - m
        out[i_out : i_out + n] = alm[i_in : i_in + n]
        i_out += n
        i_in += lmax_in + 1 - m
    return out
