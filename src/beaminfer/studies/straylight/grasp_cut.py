"""A power pattern from TICRA GRASP far-field cuts, interpolated on the sphere.

The file format (reading and writing ``.cut`` files, `GraspCut`) is
`beaminfer.formats.grasp`; this module assembles cuts into a full-sphere
`CutPattern` and integrates it.

Normalisation: the power is |E1|^2 + |E2|^2 for ICOMP 1-4 (orthonormal bases)
and |E1|^2 for ICOMP 9. GRASP normalises far fields so that |E|^2 is the gain
relative to isotropic (10 log10 |E|^2 in dBi) for a source of 4 pi W; that is
assumed, but nothing depends on it: Eq. 2 divides by the pattern's own 4 pi
integral, and ``integral_4pi() / (4 pi)`` reports the efficiency of the file's
normalisation (1 for a lossless, dBi-normalised pattern).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from beaminfer.formats.grasp import POLAR_CUT, CutFileError, GraspCut, read_cut_file
from beaminfer.studies.straylight.pattern import dircos_to_angles, healpix_integral, unit_vector

_ANGLE_TOL_DEG = 1e-6


def polar_cuts_from_gain(gain, phi_deg, theta_inc_deg: float, text: str = "beaminfer") -> list:
    """Polar cuts (theta -180..180 deg) of a power gain, as E_theta = sqrt(G), E_phi = 0.

    ``gain(theta_rad, phi_rad)`` is any pattern's ``gain`` method; ``phi_deg`` the
    cut azimuths (in [0, 180) to cover the sphere once).
    """
    n = int(round(360.0 / theta_inc_deg))
    if abs(n * theta_inc_deg - 360.0) > 1e-9:
        raise CutFileError(f"theta_inc_deg={theta_inc_deg} must divide 360")
    theta = -180.0 + theta_inc_deg * np.arange(n + 1)
    cuts = []
    for c in phi_deg:
        th = np.deg2rad(np.abs(theta))
        ph = np.deg2rad(np.where(theta < 0, c + 180.0, c))
        amp = np.sqrt(np.asarray(gain(th, ph), dtype=float))
        fields = np.stack([amp + 0j, np.zeros_like(amp) + 0j], axis=1)
        cuts.append(GraspCut(text, -180.0, theta_inc_deg, n + 1, float(c), 1, 1, 2, fields))
    return cuts


def _periodic_weights(phi: np.ndarray) -> np.ndarray:
    nxt = np.roll(phi, -1)
    nxt[-1] += 2 * np.pi
    prv = np.roll(phi, 1)
    prv[0] -= 2 * np.pi
    return 0.5 * (nxt - prv)


def _theta_integral(theta: np.ndarray, q: np.ndarray, theta_max: float) -> float:
    """Exact integral of the piecewise-linear q(theta) times sin(theta) up to theta_max."""
    if theta_max < theta[-1]:
        k = int(np.searchsorted(theta, theta_max, side="right"))
        q_end = np.interp(theta_max, theta, q)
        theta = np.append(theta[:k], theta_max)
        q = np.append(q[:k], q_end)
    a, b = theta[:-1], theta[1:]
    h = b - a
    i0 = np.cos(a) - np.cos(b)
    i1 = (np.sin(b) - b * np.cos(b)) - (np.sin(a) - a * np.cos(a))
    return float(np.sum(q[:-1] * (b * i0 - i1) / h + q[1:] * (i1 - a * i0) / h))


@dataclass(frozen=True)
class CutPattern:
    """A power pattern on a (theta, phi) grid, bilinear in theta and (periodic) phi.

    ``theta_rad`` ascending from 0 to pi, ``phi_rad`` ascending in [0, 2 pi),
    ``power`` of shape (theta, phi); the pole rows are constant in phi.
    """

    theta_rad: np.ndarray
    phi_rad: np.ndarray
    power: np.ndarray
    source: str = ""

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> CutPattern:
        """Read a GRASP cut file into a pattern (see the module notes)."""
        return cls.from_cuts(read_cut_file(path), source=str(path))

    @classmethod
    def from_cuts(cls, cuts, source: str = "") -> CutPattern:
        """Assemble polar or conical far-field cuts into a full-sphere grid."""
        where = source or "cuts"
        samples: dict[tuple[float, float], list[float]] = {}
        for cut in cuts:
            if cut.ncomp != 2:
                raise CutFileError(
                    f"{where}: line {cut.line}: NCOMP={cut.ncomp} is a near-field cut; a far-field"
                    " pattern (NCOMP=2) is needed"
                )
            p = cut.power()
            if cut.icut == POLAR_CUT:
                th = cut.positions_deg
                ph = np.full(cut.v_num, cut.c_deg)
            else:
                ph = cut.positions_deg
                th = np.full(cut.v_num, cut.c_deg)
            th = np.mod(th, 360.0)
            back = th > 180.0
            th = np.where(back, 360.0 - th, th)
            ph = np.mod(np.where(back, ph + 180.0, ph), 360.0)
            pole = (th < _ANGLE_TOL_DEG) | (th > 180.0 - _ANGLE_TOL_DEG)
            ph = np.where(pole, -1.0, ph)
            th = np.round(th, 6)
            ph = np.round(ph, 6)
            ph = np.where(ph >= 360.0, 0.0, ph)
            for t, f, v in zip(th, ph, p, strict=True):
                samples.setdefault((float(t), float(f)), []).append(float(v))
        thetas = np.array(sorted({k[0] for k in samples}))
        phis = np.array(sorted({k[1] for k in samples if k[1] >= 0.0}))
        if thetas[0] > _ANGLE_TOL_DEG or thetas[-1] < 180.0 - _ANGLE_TOL_DEG:
            raise CutFileError(
                f"{where}: the cuts cover theta {thetas[0]:g}..{thetas[-1]:g} deg only; a"
                " straylight pattern needs the full sphere (0..180 deg)"
            )
        if phis.size < 1:
            raise CutFileError(f"{where}: no sample off the poles")
        power = np.empty((thetas.size, phis.size))
        for i, t in enumerate(thetas):
            if (t, -1.0) in samples:
                power[i] = np.mean(samples[(t, -1.0)])
                continue
            for j, f in enumerate(phis):
                vals = samples.get((t, f))
                if vals is None:
                    raise CutFileError(
                        f"{where}: the cuts do not form a full theta-phi grid: no sample at"
                        f" theta={t:g} deg, phi={f:g} deg"
                    )
                power[i, j] = np.mean(vals)
        if np.any(power < 0) or not np.all(np.isfinite(power)):
            raise CutFileError(f"{where}: negative or non-finite power")
        return cls(np.deg2rad(thetas), np.deg2rad(phis), power, source)

    def gain(self, theta_rad, phi_rad) -> np.ndarray:
        """Interpolated power at beam-frame (theta, phi)."""
        theta = np.asarray(theta_rad, dtype=float)
        phi = np.mod(np.asarray(phi_rad, dtype=float), 2.0 * np.pi)
        t = self.theta_rad
        i = np.clip(np.searchsorted(t, theta, side="right") - 1, 0, t.size - 2)
        wt = np.clip((theta - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0)
        f = np.append(self.phi_rad, self.phi_rad[0] + 2.0 * np.pi)
        phi = np.where(phi < f[0], phi + 2.0 * np.pi, phi)
        j = np.clip(np.searchsorted(f, phi, side="right") - 1, 0, f.size - 2)
        wf = (phi - f[j]) / (f[j + 1] - f[j])
        j1 = np.where(j + 1 == self.phi_rad.size, 0, j + 1)
        p = self.power
        lo = p[i, j] * (1.0 - wf) + p[i, j1] * wf
        hi = p[i + 1, j] * (1.0 - wf) + p[i + 1, j1] * wf
        return lo * (1.0 - wt) + hi * wt

    def gain_dircos(self, x, y, z) -> np.ndarray:
        """Interpolated power at beam-frame direction cosines."""
        theta, phi = dircos_to_angles(np.asarray(x), np.asarray(y), np.asarray(z))
        return self.gain(theta, phi)

    def peak_gain(self) -> float:
        """Largest power on the grid."""
        return float(self.power.max())

    def _phi_integrated(self) -> np.ndarray:
        return self.power @ _periodic_weights(self.phi_rad)

    def integral_4pi(self, method: str = "exact", **kwargs) -> float:
        """4 pi integral of the interpolated power.

        ``method="exact"``: the closed-form integral of the bilinear interpolant
        (trapezoid in phi, linear times sin(theta) in theta). ``method="healpix"``:
        a HEALPix pixel sum of the interpolant (:func:`healpix_integral`).
        """
        if method == "exact":
            return _theta_integral(self.theta_rad, self._phi_integrated(), np.pi)
        if method == "healpix":
            kwargs.setdefault("cap_rad", self._main_beam_radius())
            return healpix_integral(self.gain_dircos, **kwargs)
        raise CutFileError(f"unknown integration method {method!r}: 'exact' or 'healpix'")

    def _main_beam_radius(self) -> float:
        q = self.power.max(axis=1)
        below = np.flatnonzero(q < 1e-3 * q.max())
        t30 = self.theta_rad[below[0]] if below.size else np.pi
        return float(np.clip(3.0 * t30, np.deg2rad(2.5), np.pi))

    def main_beam_fraction(self, theta_max_rad: float | None = None) -> float:
        """Fraction of the 4 pi integral within ``theta_max_rad``.

        Default: 2.5 times the angle at which the azimuthal mean falls to half its peak
        (2.5 FWHM for a Gaussian beam).
        """
        q = self._phi_integrated()
        if theta_max_rad is None:
            k = int(np.flatnonzero(q < 0.5 * q.max())[0])
            half = np.interp(
                0.5 * q.max(), q[k - 1 : k + 1][::-1], self.theta_rad[k - 1 : k + 1][::-1]
            )
            theta_max_rad = 5.0 * half
        return _theta_integral(self.theta_rad, q, theta_max_rad) / self.integral_4pi()

    def directions(self) -> np.ndarray:
        """Unit vectors (theta, phi, 3) of the grid nodes."""
        t, f = np.meshgrid(self.theta_rad, self.phi_rad, indexing="ij")
        return unit_vector(t, f)
