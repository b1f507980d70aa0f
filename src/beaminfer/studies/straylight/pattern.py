"""Full 4 pi antenna power patterns in the beam frame, and their integrals.

Beam frame: z_b is the beam axis, theta the colatitude from z_b, phi the
azimuth from x_b towards y_b (x_b is the telescope x_T, towards the spin axis,
tilted with the beam; see :func:`beaminfer.studies.straylight.accumulate.beam_frame_matrix`).
A pattern is a power gain G(theta, phi) of arbitrary normalisation: the paper's
Eq. 2 divides by its 4 pi integral, so only the shape enters the straylight.

:class:`ParametricPattern` is normalised to the main-beam peak (G(0) = 1 to
within its floor, 1e-7) and its levels are in dB relative to that peak, as in
the cuts of the paper's Fig. 1 (de Maagt et al. 1998).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from beaminfer.constants import FWHM_PER_SIGMA
from beaminfer.errors import BeamInferError

DB_TO_NEPER = np.log(10.0) / 10.0


class PatternError(BeamInferError):
    """A beam pattern has a bad parameter or cannot be evaluated where asked."""


def unit_vector(theta_rad, phi_rad) -> np.ndarray:
    """Unit vector(s) (..., 3) of colatitude ``theta_rad`` and azimuth ``phi_rad``."""
    theta_rad = np.asarray(theta_rad, dtype=float)
    phi_rad = np.asarray(phi_rad, dtype=float)
    st = np.sin(theta_rad)
    return np.stack([st * np.cos(phi_rad), st * np.sin(phi_rad), np.cos(theta_rad)], axis=-1)


def dircos_to_angles(x, y, z) -> tuple[np.ndarray, np.ndarray]:
    """(theta_rad in [0, pi], phi_rad in [0, 2 pi)) of beam-frame direction cosines."""
    theta = np.arctan2(np.hypot(x, y), z)
    phi = np.mod(np.arctan2(y, x), 2.0 * np.pi)
    return theta, phi


@dataclass(frozen=True)
class SpilloverLobe:
    """A spillover lobe: a Fisher (von Mises) bump exp((cos gamma - 1) / w^2).

    gamma is the angle from the lobe centre (``theta_deg``, ``phi_deg``); the
    lobe is a Gaussian of dispersion ``width_deg`` for small gamma and smooth
    over the whole sphere. ``level_db`` is its peak, relative to the main beam.
    """

    theta_deg: float
    phi_deg: float
    level_db: float
    width_deg: float

    def __post_init__(self):
        if not (0.0 <= self.theta_deg <= 180.0):
            raise PatternError(f"spillover lobe theta_deg={self.theta_deg} outside [0, 180]")
        if not (self.width_deg > 0.0):
            raise PatternError(f"spillover lobe width_deg={self.width_deg} must be > 0")
        if not np.isfinite(self.level_db):
            raise PatternError(f"spillover lobe level_db={self.level_db} must be finite")


def _default_lobes() -> tuple[SpilloverLobe, ...]:
    # Illustrative positions and levels, read off the description of the paper's
    # Fig. 1: the feed spillover past the subreflector, and a weaker main-reflector
    # spillover further back, both on the phi = 0 side (opposite the antispillover).
    return (SpilloverLobe(95.0, 0.0, -65.0, 8.0), SpilloverLobe(125.0, 0.0, -75.0, 12.0))


@dataclass(frozen=True)
class ParametricPattern:
    """A documented parametric full-sphere power pattern, peak-normalised.

    G = main + near + sum(lobes) + floor, all in linear power relative to the
    main-beam peak:

    - main: circular Gaussian exp(-theta^2 / (2 sigma^2)), sigma = FWHM / 2.3548;
    - near: the near-sidelobe shoulder, 10^(near_level_db/10) exp(-theta /
      near_efold) (1 - main) (it vanishes on axis and at the main-beam core);
      main and near are set to zero beyond 40 sigma and 40 e-folds, where they
      are below 1e-17 of their peaks;
    - lobes: :class:`SpilloverLobe` bumps;
    - floor: 10^(L/10) with L in dB going from ``forward_floor_db`` to
      ``back_floor_db`` as a tanh step in theta centred on
      ``floor_step_theta_deg`` of half-width ``floor_step_width_deg``; around the
      antispillover centre (``antispill_theta_deg``, ``antispill_phi_deg``) L is
      pulled down to ``antispill_level_db`` with the Fisher weight
      exp((cos gamma - 1) / w^2) of width ``antispill_width_deg``.

    Defaults follow the paper's description of Fig. 1 (de Maagt et al. 1998):
    FWHM 33', a -35 dB shoulder falling to about -65 dB at 10 deg, spillover
    lobes near theta 95 deg and 125 deg at phi 0 (-65 and -75 dB), a back floor
    of -90 dB and the antispillover region at (90 deg, 180 deg) down to -100 dB.
    Set ``near_level_db`` or ``antispill_level_db`` to None to drop that term.
    """

    fwhm_arcmin: float = 33.0
    near_level_db: float | None = -35.0
    near_efold_deg: float = 1.5
    lobes: tuple[SpilloverLobe, ...] = field(default_factory=_default_lobes)
    forward_floor_db: float = -70.0
    back_floor_db: float = -90.0
    floor_step_theta_deg: float = 90.0
    floor_step_width_deg: float = 15.0
    antispill_theta_deg: float = 90.0
    antispill_phi_deg: float = 180.0
    antispill_level_db: float | None = -100.0
    antispill_width_deg: float = 25.0

    def __post_init__(self):
        if not (self.fwhm_arcmin > 0.0 and np.isfinite(self.fwhm_arcmin)):
            raise PatternError(f"fwhm_arcmin={self.fwhm_arcmin} must be a positive number")
        for name in ("near_efold_deg", "floor_step_width_deg", "antispill_width_deg"):
            if not (getattr(self, name) > 0.0):
                raise PatternError(f"{name}={getattr(self, name)} must be > 0")
        for name in ("near_level_db", "forward_floor_db", "back_floor_db", "antispill_level_db"):
            v = getattr(self, name)
            if v is not None and not np.isfinite(v):
                raise PatternError(f"{name}={v} must be finite")
        object.__setattr__(self, "lobes", tuple(self.lobes))
        for lobe in self.lobes:
            if not isinstance(lobe, SpilloverLobe):
                raise PatternError(f"lobes must be SpilloverLobe instances, got {lobe!r}")

    @property
    def sigma_rad(self) -> float:
        """Main-beam Gaussian dispersion in radians."""
        return np.deg2rad(self.fwhm_arcmin / 60.0) / FWHM_PER_SIGMA

    def scaled(self, delta_db: float) -> ParametricPattern:
        """A copy with every sidelobe, lobe and floor level raised by ``delta_db``."""

        def up(v):
            return None if v is None else v + delta_db

        return dataclasses.replace(
            self,
            near_level_db=up(self.near_level_db),
            forward_floor_db=self.forward_floor_db + delta_db,
            back_floor_db=self.back_floor_db + delta_db,
            antispill_level_db=up(self.antispill_level_db),
            lobes=tuple(
                dataclasses.replace(lb, level_db=lb.level_db + delta_db) for lb in self.lobes
            ),
        )

    def gain_dircos(self, x, y, z) -> np.ndarray:
        """Power gain at beam-frame direction cosines (x, y, z) (unit vectors)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        z = np.asarray(z, dtype=float)
        theta = np.arctan2(np.hypot(x, y), z)
        g = np.zeros(np.broadcast(x, y, z).shape)
        # main beam and shoulder only where they are not below 1e-17 of their peak
        efold = np.deg2rad(self.near_efold_deg)
        cut = 40.0 * self.sigma_rad
        if self.near_level_db is not None:
            cut = max(cut, 40.0 * efold)
        inner = theta < cut
        if np.any(inner):
            t_in = theta[inner]
            main = np.exp(-0.5 * (t_in / self.sigma_rad) ** 2)
            if self.near_level_db is not None:
                main += np.exp(self.near_level_db * DB_TO_NEPER - t_in / efold) * (1.0 - main)
            g[inner] = main
        for lobe in self.lobes:
            n = unit_vector(np.deg2rad(lobe.theta_deg), np.deg2rad(lobe.phi_deg))
            kappa = 1.0 / np.deg2rad(lobe.width_deg) ** 2
            cosg = x * n[0] + y * n[1] + z * n[2]
            g += np.exp(lobe.level_db * DB_TO_NEPER + kappa * (cosg - 1.0))
        step = 0.5 * (
            1.0
            + np.tanh(
                (theta - np.deg2rad(self.floor_step_theta_deg))
                / np.deg2rad(self.floor_step_width_deg)
            )
        )
        level_db = self.forward_floor_db + (self.back_floor_db - self.forward_floor_db) * step
        if self.antispill_level_db is not None:
            n = unit_vector(
                np.deg2rad(self.antispill_theta_deg), np.deg2rad(self.antispill_phi_deg)
            )
            kappa = 1.0 / np.deg2rad(self.antispill_width_deg) ** 2
            w = np.exp(kappa * (x * n[0] + y * n[1] + z * n[2] - 1.0))
            level_db = level_db + (self.antispill_level_db - level_db) * w
        g += np.exp(level_db * DB_TO_NEPER)
        return g

    def gain(self, theta_rad, phi_rad) -> np.ndarray:
        """Power gain (relative to the main-beam peak) at beam-frame (theta, phi)."""
        v = unit_vector(theta_rad, phi_rad)
        return self.gain_dircos(v[..., 0], v[..., 1], v[..., 2])

    def peak_gain(self) -> float:
        """Gain on the beam axis (1 plus the forward floor)."""
        return float(self.gain_dircos(0.0, 0.0, 1.0))

    def _theta_breaks(self) -> np.ndarray:
        s = self.sigma_rad
        br = [0.0, 2 * s, 4 * s, 6 * s, 10 * s, 20 * s]
        br += list(np.deg2rad(np.arange(0.0, 180.0 + 1e-9, 5.0)))
        for lobe in self.lobes:
            w = lobe.width_deg
            br += list(
                np.deg2rad(np.clip(lobe.theta_deg + np.array([-2, -1, 0, 1, 2]) * w, 0, 180))
            )
        return np.unique(np.clip(br, 0.0, np.pi))

    def _quadrature(self, theta_max_rad: float, n_gl: int, n_phi: int) -> float:
        br = self._theta_breaks()
        br = np.unique(np.append(br[br < theta_max_rad], theta_max_rad))
        return theta_phi_quadrature(self.gain_dircos, br, n_gl=n_gl, n_phi=n_phi)

    def integral_4pi(self, method: str = "quadrature", **kwargs) -> float:
        """4 pi integral of the gain (sr, for the peak-normalised gain).

        ``method="quadrature"``: composite Gauss-Legendre in theta (breakpoints
        at the main-beam scale, every 5 deg and around each lobe) times the
        periodic trapezoid rule in phi. ``method="healpix"``: a HEALPix pixel
        sum, refined around the beam axis (see :func:`healpix_integral`).
        """
        if method == "quadrature":
            return self._quadrature(np.pi, kwargs.get("n_gl", 24), kwargs.get("n_phi", 720))
        if method == "healpix":
            kwargs.setdefault("cap_rad", max(np.deg2rad(2.5), 12 * self.sigma_rad))
            return healpix_integral(self.gain_dircos, **kwargs)
        raise PatternError(f"unknown integration method {method!r}: 'quadrature' or 'healpix'")

    def main_beam_fraction(self, theta_max_rad: float | None = None) -> float:
        """Fraction of the 4 pi integral within ``theta_max_rad`` (default 2.5 FWHM)."""
        if theta_max_rad is None:
            theta_max_rad = 2.5 * np.deg2rad(self.fwhm_arcmin / 60.0)
        if not (0.0 < theta_max_rad <= np.pi):
            raise PatternError(f"theta_max_rad={theta_max_rad} outside (0, pi]")
        return self._quadrature(theta_max_rad, 24, 720) / self.integral_4pi()


def theta_phi_quadrature(
    gain_dircos: Callable, theta_breaks_rad, *, n_gl: int = 24, n_phi: int = 720
) -> float:
    """Integral of a gain over theta in [breaks[0], breaks[-1]] and all phi.

    Composite Gauss-Legendre of order ``n_gl`` on each theta segment, periodic
    trapezoid rule with ``n_phi`` points in phi (spectrally accurate for smooth
    periodic integrands).
    """
    br = np.asarray(theta_breaks_rad, dtype=float)
    xg, wg = np.polynomial.legendre.leggauss(n_gl)
    a, b = br[:-1, None], br[1:, None]
    theta = (0.5 * (b - a) * xg + 0.5 * (b + a)).ravel()
    w_theta = (0.5 * (b - a) * wg).ravel() * np.sin(theta)
    phi = (np.arange(n_phi) + 0.5) * (2.0 * np.pi / n_phi)
    total = 0.0
    cp, sp = np.cos(phi), np.sin(phi)
    for chunk in np.array_split(np.arange(theta.size), max(1, theta.size * n_phi // 2_000_000)):
        st, ct = np.sin(theta[chunk])[:, None], np.cos(theta[chunk])[:, None]
        g = gain_dircos(st * cp, st * sp, np.broadcast_to(ct, (chunk.size, n_phi)))
        total += float(np.sum(g.sum(axis=1) * w_theta[chunk]))
    return total * (2.0 * np.pi / n_phi)


def healpix_integral(
    gain_dircos: Callable,
    *,
    nside_lo: int = 256,
    nside_hi: int = 8192,
    cap_rad: float = np.deg2rad(2.5),
    chunk: int = 1 << 20,
) -> float:
    """4 pi integral of a gain as a HEALPix pixel sum, refined near the beam axis.

    The sphere is tiled with NESTED pixels at ``nside_lo``; those whose centre is
    within ``cap_rad`` of the beam axis (z) are replaced by their children at
    ``nside_hi``. Each pixel contributes gain(centre) times its area.
    """
    import healpy as hp

    if nside_hi % nside_lo or not (hp.isnsideok(nside_lo) and hp.isnsideok(nside_hi)):
        raise PatternError(f"nside_hi={nside_hi} must be a power-of-2 multiple of {nside_lo}")
    npix = hp.nside2npix(nside_lo)
    x, y, z = hp.pix2vec(nside_lo, np.arange(npix), nest=True)
    refine = z > np.cos(cap_rad)
    keep = ~refine
    total = float(np.sum(gain_dircos(x[keep], y[keep], z[keep]))) * hp.nside2pixarea(nside_lo)
    k2 = (nside_hi // nside_lo) ** 2
    parents = np.flatnonzero(refine)
    area_hi = hp.nside2pixarea(nside_hi)
    step = max(1, chunk // k2)
    for i in range(0, parents.size, step):
        kids = (parents[i : i + step, None] * k2 + np.arange(k2)).ravel()
        xh, yh, zh = hp.pix2vec(nside_hi, kids, nest=True)
        total += float(np.sum(gain_dircos(xh, yh, zh))) * area_hi
    return total


def directivity_dbi(peak_gain: float, integral_4pi_sr: float) -> float:
    """Peak directivity in dBi: 10 log10(4 pi G_peak / integral G dOmega)."""
    return float(10.0 * np.log10(4.0 * np.pi * peak_gain / integral_4pi_sr))
