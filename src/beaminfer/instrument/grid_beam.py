"""Tabulated beams: a power pattern on a regular grid of direction-cosine offsets.

A `GridBeam` holds the power response J (peak 1) on a regular grid of offsets
``(u, v) = (x_T - x*, y_T - y*)`` from the nominal beam centre ``(x*, y*)``, in the
direction cosines of the telescope frame (see ``docs/beams.md``). It is what the
simulator evaluates for non-Gaussian beams (physical optics, GRASP files), through
`GridBeam.response` and `GridBeam.omega_main_sr`, exactly as it does for Eq. 1.

The module also holds the shape measurements used on any tabulated beam: the peak
position, FWHM along a cut, and elliptical-Gaussian principal axes from a fit or from
second moments of the main lobe.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from beaminfer.constants import ARCMIN_PER_RAD, FWHM_PER_SIGMA
from beaminfer.errors import BeamInferError
from beaminfer.formats.grasp import (
    GraspGrid,
    GraspGridSet,
    grid_to_uv,
    read_grasp_grid,
    uv_to_grid,
    write_grasp_grid,
)
from beaminfer.instrument.beams import gaussian_response

__all__ = [
    "BeamError",
    "GridBeam",
    "BeamShape",
    "fwhm_cut",
    "gaussian_fit",
    "second_moments",
    "main_lobe_mask",
]

_METHODS = ("linear", "cubic")


class BeamError(BeamInferError):
    """A beam definition, beam parameter or tabulated beam is invalid."""


def _axis(name: str, a) -> np.ndarray:
    a = np.array(a, dtype=np.float64).ravel()
    if a.size < 2:
        raise BeamError(f"GridBeam {name} needs at least 2 grid points, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise BeamError(f"GridBeam {name} has non-finite values")
    d = np.diff(a)
    if not np.all(d > 0):
        raise BeamError(f"GridBeam {name} must be strictly increasing")
    step = (a[-1] - a[0]) / (a.size - 1)
    if np.max(np.abs(d - step)) > 1e-6 * step:
        raise BeamError(
            f"GridBeam {name} must be uniformly spaced (max step deviation "
            f"{np.max(np.abs(d - step)) / step:.2e} of the step)"
        )
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False, repr=False)
class GridBeam:
    """Power pattern tabulated on a regular grid of direction-cosine offsets.

    Parameters
    ----------
    u_rad, v_rad : array_like, 1-D
        Increasing, uniformly spaced offsets ``x_T - x*`` and ``y_T - y*`` (direction
        cosines, i.e. radians for small offsets).
    power : array_like, shape (len(u_rad), len(v_rad))
        ``power[i, j]`` is the response at ``(u_rad[i], v_rad[j])``; non-negative. It is
        normalised on construction to its peak, found between the samples by the fit
        of `peak_offset` (so the largest sample may be slightly below 1).
    x_star, y_star : float
        Nominal beam centre in telescope-frame direction cosines (Table 1 convention).
        The peak may sit off this centre (see `peak_offset`).
    method : {"cubic", "linear"}
        Interpolation used by `response` (scipy ``RegularGridInterpolator``).
    meta : mapping
        Provenance (source file, optics parameters); not used in computations.
    """

    u_rad: np.ndarray
    v_rad: np.ndarray
    power: np.ndarray
    x_star: float = 0.0
    y_star: float = 0.0
    method: str = "cubic"
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        u = _axis("u_rad", self.u_rad)
        v = _axis("v_rad", self.v_rad)
        p = np.array(self.power, dtype=np.float64)
        if p.shape != (u.size, v.size):
            raise BeamError(
                f"GridBeam power has shape {p.shape}, expected (len(u_rad), len(v_rad)) = "
                f"({u.size}, {v.size})"
            )
        if not np.all(np.isfinite(p)):
            raise BeamError("GridBeam power has non-finite values")
        pmax = float(p.max())
        if pmax <= 0.0:
            raise BeamError("GridBeam power has no positive value")
        if p.min() < -1e-12 * pmax:
            raise BeamError(
                f"GridBeam power must be non-negative (min {p.min() / pmax:.3e} of peak)"
            )
        p = np.clip(p, 0.0, None) / pmax
        p /= math.exp(_peak_fit(p)[4])  # the peak between samples, not the largest sample
        p.setflags(write=False)
        if self.method not in _METHODS:
            raise BeamError(f"GridBeam method must be one of {_METHODS}, got {self.method!r}")
        if self.method == "cubic" and min(u.size, v.size) < 4:
            raise BeamError("GridBeam method 'cubic' needs at least 4 points per axis")
        for name in ("x_star", "y_star"):
            val = float(getattr(self, name))
            if not math.isfinite(val) or abs(val) >= 1.0:
                raise BeamError(f"GridBeam {name} = {val} is not a direction cosine")
            object.__setattr__(self, name, val)
        object.__setattr__(self, "u_rad", u)
        object.__setattr__(self, "v_rad", v)
        object.__setattr__(self, "power", p)
        object.__setattr__(self, "meta", dict(self.meta))

    def __repr__(self) -> str:
        am = ARCMIN_PER_RAD
        return (
            f"GridBeam({self.u_rad.size}x{self.v_rad.size}, u [{self.u_rad[0] * am:.2f}, "
            f"{self.u_rad[-1] * am:.2f}] arcmin, v [{self.v_rad[0] * am:.2f}, "
            f"{self.v_rad[-1] * am:.2f}] arcmin, step {self.du_rad * am:.4g} x "
            f"{self.dv_rad * am:.4g} arcmin, x_star={self.x_star!r}, y_star={self.y_star!r}, "
            f"method={self.method!r})"
        )

    # ------------------------------------------------------------------ grid properties
    @property
    def du_rad(self) -> float:
        """Grid step along u."""
        return float((self.u_rad[-1] - self.u_rad[0]) / (self.u_rad.size - 1))

    @property
    def dv_rad(self) -> float:
        """Grid step along v."""
        return float((self.v_rad[-1] - self.v_rad[0]) / (self.v_rad.size - 1))

    @cached_property
    def omega_main_sr(self) -> float:
        """Solid angle of the tabulated pattern, ``sum(power) * du * dv`` (sr).

        This is the integral over the direction-cosine plane, the convention of the
        paper's Eq. 1 (for a Gaussian it is ``2 pi sigma_+ sigma_-``). See `omega_sky_sr`
        for the true solid angle on the sphere.
        """
        return float(self.power.sum() * self.du_rad * self.dv_rad)

    def omega_sky_sr(self) -> float:
        """Solid angle on the sphere, ``sum(power / w) du dv`` with ``w = sqrt(1-x^2-y^2)``.

        ``dOmega = dx dy / w`` for direction cosines (x, y): 1/w = 1.0048 at the 30 GHz
        beam centre (5.6 deg off axis), so this exceeds `omega_main_sr` by about 0.5 %.
        """
        x = self.x_star + self.u_rad[:, None]
        y = self.y_star + self.v_rad[None, :]
        w = np.sqrt(1.0 - x * x - y * y)
        return float(np.sum(self.power / w) * self.du_rad * self.dv_rad)

    # ------------------------------------------------------------------ evaluation
    @cached_property
    def _interp(self):
        from scipy.interpolate import RegularGridInterpolator

        return RegularGridInterpolator(
            (self.u_rad, self.v_rad),
            self.power,
            method=self.method,
            bounds_error=False,
            fill_value=0.0,
        )

    def response_offset(self, u_rad, v_rad) -> np.ndarray:
        """Response at offsets ``(u, v)`` from the beam centre; 0 outside the grid."""
        u, v = np.broadcast_arrays(np.asarray(u_rad, np.float64), np.asarray(v_rad, np.float64))
        pts = np.stack([u.ravel(), v.ravel()], axis=-1)
        out = self._interp(pts).reshape(u.shape)
        return np.clip(out, 0.0, None)

    def response(self, x_t, y_t) -> np.ndarray:
        """Response J at telescope-frame direction cosines ``(x_T, y_T)`` (arrays).

        Interpolated on the grid (`method`); 0 outside it; never negative.
        """
        return self.response_offset(
            np.asarray(x_t, np.float64) - self.x_star, np.asarray(y_t, np.float64) - self.y_star
        )

    def peak_offset(self) -> tuple[float, float]:
        """Offset ``(u, v)`` of the peak from ``(x*, y*)`` (rad).

        A quadratic fit to log(power) on the 3x3 pixels around the maximum (exact for a
        Gaussian peak); the maximum pixel itself when it lies on the grid edge.
        """
        i, j, da, db, _ = _peak_fit(self.power)
        return float(self.u_rad[i] + da * self.du_rad), float(self.v_rad[j] + db * self.dv_rad)

    def main_beam_fraction(
        self, radius_rad: float | None = None, level_db: float | None = None
    ) -> float:
        """Fraction of the grid's power in the main beam.

        Give exactly one of ``radius_rad`` (pixels within that distance of the peak) or
        ``level_db`` (the main lobe: pixels above ``10**(level_db/10)`` connected to the
        peak, see `main_lobe_mask`). Pixels are counted whole, by their centres.
        """
        if (radius_rad is None) == (level_db is None):
            raise BeamError("main_beam_fraction needs exactly one of radius_rad, level_db")
        if radius_rad is not None:
            if not radius_rad > 0:
                raise BeamError(f"radius_rad must be > 0, got {radius_rad}")
            u0, v0 = self.peak_offset()
            r2 = (self.u_rad[:, None] - u0) ** 2 + (self.v_rad[None, :] - v0) ** 2
            mask = r2 <= radius_rad**2
        else:
            mask = main_lobe_mask(self, level_db)
        return float(self.power[mask].sum() / self.power.sum())

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_function(
        cls,
        func: Callable[[np.ndarray, np.ndarray], np.ndarray],
        *,
        x_star: float,
        y_star: float,
        half_width_rad: float,
        step_rad: float,
        half_width_v_rad: float | None = None,
        step_v_rad: float | None = None,
        method: str = "cubic",
        meta: Mapping[str, Any] | None = None,
    ) -> GridBeam:
        """Tabulate ``func(u, v)`` (offsets in rad, 2-D arrays, ``ij`` indexing).

        The grid is ``u = k * step_rad`` for integers ``|k| <= ceil(half_width/step)``,
        so the centre ``(0, 0)`` is a grid point; likewise for v.
        """
        hv = half_width_rad if half_width_v_rad is None else half_width_v_rad
        sv = step_rad if step_v_rad is None else step_v_rad
        axes = []
        for name, hw, st in (("u", half_width_rad, step_rad), ("v", hv, sv)):
            if not (hw > 0 and st > 0 and math.isfinite(hw) and math.isfinite(st)):
                raise BeamError(f"from_function: half width and step along {name} must be > 0")
            n = int(math.ceil(hw / st - 1e-9))
            axes.append(st * np.arange(-n, n + 1, dtype=np.float64))
        uu, vv = np.meshgrid(axes[0], axes[1], indexing="ij")
        p = np.asarray(func(uu, vv), dtype=np.float64)
        if p.shape != uu.shape:
            raise BeamError(f"from_function: func returned shape {p.shape}, expected {uu.shape}")
        return cls(axes[0], axes[1], p, x_star, y_star, method, dict(meta or {}))

    @classmethod
    def elliptical_gaussian(
        cls,
        sigma_plus_rad: float,
        sigma_minus_rad: float,
        eps_rad: float,
        *,
        x_star: float,
        y_star: float,
        half_width_sigma: float = 7.0,
        step_sigma: float = 0.1,
        method: str = "cubic",
    ) -> GridBeam:
        """The paper's Eq. 1 on a grid (half width and step in units of sigma_+ / sigma_-)."""
        sp, sm = float(sigma_plus_rad), float(sigma_minus_rad)
        if not (sp > 0 and sm > 0):
            raise BeamError(f"sigma_plus_rad, sigma_minus_rad must be > 0, got {sp}, {sm}")

        def gauss(u, v):
            return gaussian_response(u, v, 0.0, 0.0, sp, sm, eps_rad)

        smax = max(sp, sm)
        return cls.from_function(
            gauss,
            x_star=x_star,
            y_star=y_star,
            half_width_rad=half_width_sigma * smax,
            step_rad=step_sigma * min(sp, sm),
            method=method,
            meta={
                "model": "elliptical_gaussian",
                "sigma_plus_rad": sp,
                "sigma_minus_rad": sm,
                "eps_rad": float(eps_rad),
            },
        )

    # ------------------------------------------------------------------ GRASP files
    def to_grasp(
        self, path: str | os.PathLike, *, header: tuple[str, ...] = (), force: bool = True
    ) -> Path:
        """Write the beam as a GRASP uv grid (IGRID 1, ICOMP 3, F1 = sqrt(power), F2 = 0).

        The grid coordinates are the offsets (u, v); x* and y* go in header lines
        ``x_star = ...``, ``y_star = ...`` that `from_grasp` reads back.
        """
        f = np.zeros(self.power.shape + (2,), dtype=np.complex128)
        f[..., 0] = np.sqrt(self.power)
        s = GraspGridSet(
            0,
            0,
            float(self.u_rad[0]),
            float(self.v_rad[0]),
            float(self.u_rad[-1]),
            float(self.v_rad[-1]),
            f,
        )
        head = (
            "beaminfer GridBeam: power pattern, uv offsets from the beam centre",
            f"x_star = {self.x_star:.17e}",
            f"y_star = {self.y_star:.17e}",
            *header,
        )
        return write_grasp_grid(path, GraspGrid(head, icomp=3, igrid=1, sets=(s,)), force=force)

    @classmethod
    def from_grasp(
        cls,
        path: str | os.PathLike,
        *,
        x_star: float | None = None,
        y_star: float | None = None,
        set_index: int = 0,
        component: str = "total",
        method: str = "cubic",
    ) -> GridBeam:
        """Read a GRASP grid file as a beam.

        Parameters
        ----------
        path : path-like
            A ``.grd`` file (see `beaminfer.formats.grasp`).
        x_star, y_star : float, optional
            Beam centre; the file's (u, v) are taken as offsets from it. Default: the
            ``x_star = ``/``y_star = `` header lines written by `to_grasp`, else 0 (the
            file's u, v are then absolute telescope-frame direction cosines).
        set_index : int
            Which field set (beam) of the file.
        component : {"total", "first", "second"}
            Power from all components (default) or one (see `GraspGrid.power`).
        method : {"cubic", "linear"}
            Interpolation of the returned beam, also used to resample non-uv grids.

        Notes
        -----
        The power is ``sum |F_c|^2`` of the field components, renormalised to its peak
        (the file's peak value is kept in ``meta["peak_power_file"]``). IGRID 1 grids
        are used as they are; IGRID 4-7 grids are resampled (interpolating the power in
        the file's own coordinates) onto a regular (u, v) grid spanning the bounding
        box of the file's points, with the file's finest angular step; points of that
        box outside the file's coverage get 0.
        """
        g = read_grasp_grid(path)
        if not 0 <= set_index < g.nset:
            raise BeamError(f"{path}: set_index {set_index} out of range (NSET = {g.nset})")
        s = g.sets[set_index]
        p = g.power(set_index, component)
        head = _header_values(g.header)
        xs = head.get("x_star", 0.0) if x_star is None else float(x_star)
        ys = head.get("y_star", 0.0) if y_star is None else float(y_star)
        meta = {
            "source": str(path),
            "igrid": g.igrid,
            "icomp": g.icomp,
            "set_index": set_index,
            "component": component,
            "peak_power_file": float(p.max()),
            "frequencies_ghz": g.frequencies_ghz,
        }
        x, y = s.x, s.y
        if g.igrid == 1:
            if s.nx < 2 or s.ny < 2:
                raise BeamError(f"{path}: a uv grid needs NX, NY >= 2, got {s.nx} x {s.ny}")
            if x[0] > x[-1]:
                x, p = x[::-1], p[::-1, :]
            if y[0] > y[-1]:
                y, p = y[::-1], p[:, ::-1]
            return cls(x, y, p, xs, ys, method, meta)
        uu, vv = grid_to_uv(g.igrid, x[:, None], y[None, :])
        step = min(abs(s.dx), abs(s.dy)) if s.dx and s.dy else max(abs(s.dx), abs(s.dy))
        step = math.radians(step)
        if step <= 0:
            raise BeamError(f"{path}: grid has no extent to resample")
        ua = _span_axis(uu.min(), uu.max(), step)
        va = _span_axis(vv.min(), vv.max(), step)
        pu = _resample_native(g.igrid, x, y, p, ua, va, method)
        meta["resampled_from_igrid"] = g.igrid
        return cls(ua, va, pu, xs, ys, method, meta)


def _peak_fit(power: np.ndarray) -> tuple[int, int, float, float, float]:
    """Maximum pixel (i, j), sub-pixel offset (da, db) in steps and log of the peak value.

    Fits ``log power`` with a quadratic on the 3x3 pixels around the maximum; falls back
    to the pixel itself on the grid edge, at zeros, or when the fit has no maximum.
    """
    i, j = np.unravel_index(int(np.argmax(power)), power.shape)
    i, j = int(i), int(j)
    at_pixel = (i, j, 0.0, 0.0, math.log(float(power[i, j])))
    if not (0 < i < power.shape[0] - 1 and 0 < j < power.shape[1] - 1):
        return at_pixel
    patch = power[i - 1 : i + 2, j - 1 : j + 2]
    if np.any(patch <= 0):
        return at_pixel
    a, b = (x.ravel() for x in np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij"))
    design = np.stack([np.ones(9), a, b, a * a, a * b, b * b], axis=1)
    c = np.linalg.lstsq(design, np.log(patch).ravel(), rcond=None)[0]
    hess = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
    if np.linalg.det(hess) <= 0 or hess[0, 0] >= 0:
        return at_pixel
    d = np.linalg.solve(hess, -c[1:3])
    if np.max(np.abs(d)) > 1.0:
        return at_pixel
    log_peak = float(c[0] + 0.5 * c[1:3] @ d)
    if not at_pixel[4] <= log_peak <= at_pixel[4] + 0.1:
        return at_pixel
    return i, j, float(d[0]), float(d[1]), log_peak


def _header_values(header) -> dict[str, float]:
    out = {}
    for line in header:
        m = re.match(r"\s*(x_star|y_star)\s*=\s*(\S+)\s*$", line)
        if m:
            try:
                out[m.group(1)] = float(m.group(2))
            except ValueError:
                raise BeamError(f"header line {line!r}: {m.group(1)} is not a number") from None
    return out


def _span_axis(lo: float, hi: float, step: float) -> np.ndarray:
    n = max(int(math.floor((hi - lo) / step + 1e-9)), 1)
    centre = 0.5 * (lo + hi)
    return centre + step * (np.arange(n + 1) - 0.5 * n)


def _resample_native(igrid, x, y, p, ua, va, method):
    """Power on the regular (ua, va) grid from a grid regular in GRASP coordinates (x, y)."""
    from scipy.interpolate import RegularGridInterpolator

    if x[0] > x[-1]:
        x, p = x[::-1], p[::-1, :]
    if y[0] > y[-1]:
        y, p = y[::-1], p[:, ::-1]
    if igrid == 7 and x.size > 1:
        dphi = x[1] - x[0]
        if abs(x[-1] + dphi - x[0] - 360.0) < 1e-6 * 360.0:  # open periodic phi: close it
            x = np.append(x, x[0] + 360.0)
            p = np.concatenate([p, p[:1]], axis=0)
        elif abs(x[-1] + dphi - x[0] - 180.0) < 1e-6 * 180.0 and np.allclose(
            y, -y[::-1], atol=1e-9 * max(1.0, float(np.max(np.abs(y))))
        ):  # phi over 180 deg, theta symmetric: (phi + 180, theta) is (phi, -theta)
            x = np.append(x, x[0] + 180.0)
            p = np.concatenate([p, p[:1, ::-1]], axis=0)
    if method == "cubic" and min(x.size, y.size) < 4:
        method = "linear"
    interp = RegularGridInterpolator(
        (x, y), p, method=method, bounds_error=False, fill_value=np.nan
    )
    uu, vv = np.meshgrid(ua, va, indexing="ij")
    a, b = uv_to_grid(igrid, uu, vv)
    cands = [(a, b)]
    if igrid == 7:  # the same direction as (phi - 360, theta) or (phi -+ 180, -theta)
        cands += [(a - 360.0, b), (a - 180.0, -b), (a + 180.0, -b)]
    out = np.full(uu.shape, np.nan)
    for ca, cb in cands:
        todo = np.isnan(out)
        if not todo.any():
            break
        out[todo] = interp(np.stack([ca[todo], cb[todo]], axis=-1))
    return np.clip(np.nan_to_num(out, nan=0.0), 0.0, None)


# ============================================================================ shape


@dataclass(frozen=True)
class BeamShape:
    """Elliptical-Gaussian description of a beam's main lobe.

    Attributes
    ----------
    u0_rad, v0_rad : float
        Centre offset from (x*, y*).
    sigma_major_rad, sigma_minor_rad : float
        Principal dispersions (sigma_+ >= sigma_-).
    angle_rad : float
        Major axis angle from x_T towards y_T, in (-pi/2, pi/2] (the paper's epsilon).
    """

    u0_rad: float
    v0_rad: float
    sigma_major_rad: float
    sigma_minor_rad: float
    angle_rad: float

    @property
    def sigma_rad(self) -> float:
        """The paper's beam sigma, sqrt(sigma_+ sigma_-)."""
        return math.sqrt(self.sigma_major_rad * self.sigma_minor_rad)

    @property
    def fwhm_rad(self) -> float:
        """Geometric-mean FWHM, 2 sqrt(2 ln 2) sigma."""
        return FWHM_PER_SIGMA * self.sigma_rad

    @property
    def fwhm_major_rad(self) -> float:
        """FWHM along the major axis."""
        return FWHM_PER_SIGMA * self.sigma_major_rad

    @property
    def fwhm_minor_rad(self) -> float:
        """FWHM along the minor axis."""
        return FWHM_PER_SIGMA * self.sigma_minor_rad

    @property
    def ellipticity(self) -> float:
        """r = sigma_+ / sigma_- >= 1."""
        return self.sigma_major_rad / self.sigma_minor_rad


def _shape_from_cov(u0, v0, cov) -> BeamShape:
    evals, evecs = np.linalg.eigh(cov)
    if evals[0] <= 0:
        raise BeamError("main lobe has a degenerate shape (non-positive second moment)")
    major = evecs[:, 1]
    ang = math.atan2(major[1], major[0])
    if ang <= -math.pi / 2:
        ang += math.pi
    elif ang > math.pi / 2:
        ang -= math.pi
    return BeamShape(float(u0), float(v0), math.sqrt(evals[1]), math.sqrt(evals[0]), ang)


def main_lobe_mask(beam: GridBeam, level_db: float) -> np.ndarray:
    """Boolean mask of the pixels above ``10**(level_db/10)`` connected to the peak."""
    from scipy import ndimage

    if not level_db < 0:
        raise BeamError(f"level_db must be < 0 (dB below the peak), got {level_db}")
    above = beam.power >= 10.0 ** (level_db / 10.0)
    labels, _ = ndimage.label(above)
    peak = np.unravel_index(int(np.argmax(beam.power)), beam.power.shape)
    mask = labels == labels[peak]
    edge = mask[0, :].any() or mask[-1, :].any() or mask[:, 0].any() or mask[:, -1].any()
    if edge:
        raise BeamError(f"the {level_db} dB main lobe reaches the grid edge: grid too small")
    return mask


def second_moments(beam: GridBeam, level_db: float = -20.0) -> BeamShape:
    """Principal axes from the power-weighted second moments of the main lobe.

    The moments of the pixels above ``level_db`` (connected to the peak) are divided
    by the factor a Gaussian truncated at that contour has,
    ``[1 - (1 + S) e^-S] / (1 - e^-S)`` with ``S = -ln 10**(level_db/10)``, so the
    result is exact for an elliptical Gaussian.
    """
    mask = main_lobe_mask(beam, level_db)
    uu, vv = np.meshgrid(beam.u_rad, beam.v_rad, indexing="ij")
    w = beam.power[mask]
    uw, vw = uu[mask], vv[mask]
    tot = w.sum()
    u0, v0 = (w * uw).sum() / tot, (w * vw).sum() / tot
    du, dv = uw - u0, vw - v0
    cov = (
        np.array(
            [[(w * du * du).sum(), (w * du * dv).sum()], [(w * du * dv).sum(), (w * dv * dv).sum()]]
        )
        / tot
    )
    big_s = -math.log(10.0 ** (level_db / 10.0))
    factor = (1.0 - (1.0 + big_s) * math.exp(-big_s)) / (1.0 - math.exp(-big_s))
    return _shape_from_cov(u0, v0, cov / factor)


def gaussian_fit(beam: GridBeam, level_db: float = -20.0) -> BeamShape:
    """Least-squares elliptical Gaussian (free amplitude) to the main lobe above ``level_db``."""
    from scipy.optimize import least_squares

    mask = main_lobe_mask(beam, level_db)
    uu, vv = np.meshgrid(beam.u_rad, beam.v_rad, indexing="ij")
    uw, vw, pw = uu[mask], vv[mask], beam.power[mask]
    start = second_moments(beam, level_db)
    scale = start.sigma_rad

    def model(q):
        amp, u0, v0, ls1, ls2, ang = q
        sp, sm = scale * math.exp(ls1), scale * math.exp(ls2)
        return amp * gaussian_response(uw, vw, u0 * scale, v0 * scale, sp, sm, ang)

    q0 = [
        1.0,
        start.u0_rad / scale,
        start.v0_rad / scale,
        math.log(start.sigma_major_rad / scale),
        math.log(start.sigma_minor_rad / scale),
        start.angle_rad,
    ]
    res = least_squares(lambda q: model(q) - pw, q0, method="lm", xtol=1e-12, ftol=1e-12)
    if not res.success:
        raise BeamError(f"elliptical Gaussian fit failed: {res.message}")
    _, u0, v0, ls1, ls2, ang = res.x
    s1, s2 = scale * math.exp(ls1), scale * math.exp(ls2)
    c, s = math.cos(ang), math.sin(ang)
    rot = np.array([[c, -s], [s, c]])
    cov = rot @ np.diag([s1 * s1, s2 * s2]) @ rot.T
    return _shape_from_cov(u0 * scale, v0 * scale, cov)


def fwhm_cut(
    beam: GridBeam, angle_rad: float, *, through: tuple[float, float] | None = None
) -> float:
    """Full width at half maximum along a straight cut (rad).

    The cut passes through ``through`` (offsets; default the peak, `GridBeam.peak_offset`)
    at ``angle_rad`` from x_T towards y_T; the half-power points are the first crossings
    of 0.5 x the response at that point on either side, refined by root finding on the
    interpolated beam.
    """
    from scipy.optimize import brentq

    u0, v0 = beam.peak_offset() if through is None else through
    c, s = math.cos(angle_rad), math.sin(angle_rad)

    def f(t):
        return float(beam.response_offset(u0 + t * c, v0 + t * s)) - half

    half = 0.5 * float(beam.response_offset(u0, v0))
    step = 0.25 * min(beam.du_rad, beam.dv_rad)
    reach = math.hypot(beam.u_rad[-1] - beam.u_rad[0], beam.v_rad[-1] - beam.v_rad[0])
    t = np.arange(step, reach, step)
    width = 0.0
    for sign in (1.0, -1.0):
        vals = beam.response_offset(u0 + sign * t * c, v0 + sign * t * s) - half
        below = np.nonzero(vals < 0)[0]
        if below.size == 0:
            raise BeamError("the half-power point of the cut lies outside the grid")
        k = int(below[0])
        lo = 0.0 if k == 0 else t[k - 1]
        width += brentq(lambda x, sg=sign: f(sg * x), lo, t[k], xtol=1e-12 * reach)
    return width
