"""Physical-optics main beams: the far field of a tapered, aberrated aperture by FFT.

The scalar Fraunhofer far field of an aperture field ``A(X, Y)`` (metres, axes along
x_T and y_T) is, in direction cosines (x, y),

    E(x, y) = int A(X, Y) exp(-i k (x X + y Y)) dX dY,      k = 2 pi / lambda.

A linear aperture phase ``k (x* X + y* Y)`` (the feed offset that points the beam
off axis) shifts the pattern exactly to ``(x*, y*)``, so the pattern is computed on
offsets ``(u, v) = (x - x*, y - y*)`` with that phase removed. The aperture is
elliptical (semi-axes a >= b, major axis at ``aperture_angle_deg`` from x_T towards
y_T), illuminated by a Gaussian taper that falls to ``edge_taper_db`` (power) at the
rim, with Zernike phase aberrations. The power pattern |E|^2 is normalised to its
peak and returned as a `GridBeam`.

Zernike terms use Noll's normalisation (unit rms over the unit disc) on the aperture
mapped to the unit disc, ``rho = |(p/a, q/b)|`` with (p, q) the aperture principal
coordinates, the polar angle measured from x_T; coefficients are in waves rms, the
phase is ``2 pi sum_j c_j Z_j`` (multiply by 2 pi for radians rms). A positive
``coma_x`` puts the peak at negative u and the comatic shoulder at positive u; a
positive ``tilt_x`` of c waves moves the beam by ``+2 c lambda / a`` along x_T.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from beaminfer.config.schema import build, parse_toml, reject_unknown, require
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR, RAD_PER_ARCMIN, SPEED_OF_LIGHT_KM_S
from beaminfer.errors import ScenarioError
from beaminfer.instrument.grid_beam import BeamError, GridBeam, _peak_fit

__all__ = [
    "ZERNIKE_TERMS",
    "zernike",
    "PhysicalOptics",
    "aperture_field",
    "physical_optics_beam",
    "load_physical_optics",
    "edge_taper_alpha",
]

#: Zernike terms by name: (Noll index, description).
ZERNIKE_TERMS: dict[str, tuple[int, str]] = {
    "tilt_x": (2, "2 rho cos(t)"),
    "tilt_y": (3, "2 rho sin(t)"),
    "defocus": (4, "sqrt(3) (2 rho^2 - 1)"),
    "astig_45": (5, "sqrt(6) rho^2 sin(2t)"),
    "astig_0": (6, "sqrt(6) rho^2 cos(2t)"),
    "coma_y": (7, "sqrt(8) (3 rho^3 - 2 rho) sin(t)"),
    "coma_x": (8, "sqrt(8) (3 rho^3 - 2 rho) cos(t)"),
    "trefoil_y": (9, "sqrt(8) rho^3 sin(3t)"),
    "trefoil_x": (10, "sqrt(8) rho^3 cos(3t)"),
    "spherical": (11, "sqrt(5) (6 rho^4 - 6 rho^2 + 1)"),
}


def zernike(name: str, rho, theta) -> np.ndarray:
    """Noll-normalised Zernike polynomial ``name`` (see `ZERNIKE_TERMS`) at (rho, theta)."""
    r = np.asarray(rho, dtype=np.float64)
    t = np.asarray(theta, dtype=np.float64)
    if name == "tilt_x":
        return 2.0 * r * np.cos(t)
    if name == "tilt_y":
        return 2.0 * r * np.sin(t)
    if name == "defocus":
        return math.sqrt(3.0) * (2.0 * r**2 - 1.0)
    if name == "astig_45":
        return math.sqrt(6.0) * r**2 * np.sin(2.0 * t)
    if name == "astig_0":
        return math.sqrt(6.0) * r**2 * np.cos(2.0 * t)
    if name == "coma_y":
        return math.sqrt(8.0) * (3.0 * r**3 - 2.0 * r) * np.sin(t)
    if name == "coma_x":
        return math.sqrt(8.0) * (3.0 * r**3 - 2.0 * r) * np.cos(t)
    if name == "trefoil_y":
        return math.sqrt(8.0) * r**3 * np.sin(3.0 * t)
    if name == "trefoil_x":
        return math.sqrt(8.0) * r**3 * np.cos(3.0 * t)
    if name == "spherical":
        return math.sqrt(5.0) * (6.0 * r**4 - 6.0 * r**2 + 1.0)
    raise BeamError(f"unknown Zernike term {name!r}; known: {sorted(ZERNIKE_TERMS)}")


def edge_taper_alpha(edge_taper_db: float) -> float:
    """Amplitude taper exponent: ``A = exp(-alpha rho^2)`` has power ``edge_taper_db`` at rho=1."""
    return -float(edge_taper_db) * math.log(10.0) / 20.0


@dataclass(frozen=True)
class PhysicalOptics:
    """Parameters of a physical-optics beam (all keys of the TOML file).

    Attributes
    ----------
    frequency_ghz : float
        Frequency.
    aperture_major_m, aperture_minor_m : float
        Aperture diameters along its principal axes (minor <= major; equal: circular;
        ``aperture_minor_m`` None means circular).
    aperture_angle_deg : float
        Angle of the aperture's major axis from x_T towards y_T. The beam is narrowest
        along it: the beam's major axis is at ``aperture_angle_deg + 90``.
    edge_taper_db : float
        Illumination power at the rim relative to the centre (dB, < 0; -30 typical).
    zernike_waves : mapping
        Zernike coefficients in waves rms by name (`ZERNIKE_TERMS`).
    beam_offset_arcmin : (float, float)
        Pointing offset (du, dv) of the beam from (x*, y*) made by an extra linear
        aperture phase (a residual feed offset); (0, 0) by default.
    x_star, y_star : float
        Nominal beam centre in telescope-frame direction cosines.
    grid_half_width_arcmin, grid_step_arcmin : float
        Output grid: offsets ``k * step`` for ``|k| <= ceil(half_width / step)``.
    aperture_samples : int
        Minimum number of aperture samples across the major diameter.
    """

    frequency_ghz: float = 30.0
    aperture_major_m: float = 1.5
    aperture_minor_m: float | None = None
    aperture_angle_deg: float = 0.0
    edge_taper_db: float = -30.0
    zernike_waves: Mapping[str, float] = field(default_factory=dict)
    beam_offset_arcmin: tuple[float, float] = (0.0, 0.0)
    x_star: float = DESIGN_X_STAR
    y_star: float = DESIGN_Y_STAR
    grid_half_width_arcmin: float = 150.0
    grid_step_arcmin: float = 1.0
    aperture_samples: int = 128

    def __post_init__(self):
        def real(name, lo=None, hi=None):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float):
                raise BeamError(f"physical optics: {name} must be a number, got {val!r}")
            val = float(val)
            if not math.isfinite(val):
                raise BeamError(f"physical optics: {name} must be finite, got {val}")
            if lo is not None and val <= lo:
                raise BeamError(f"physical optics: {name} = {val} must be > {lo}")
            if hi is not None and val >= hi:
                raise BeamError(f"physical optics: {name} = {val} must be < {hi}")
            object.__setattr__(self, name, val)

        real("frequency_ghz", 0.0)
        real("aperture_major_m", 0.0)
        if self.aperture_minor_m is None:
            object.__setattr__(self, "aperture_minor_m", float(self.aperture_major_m))
        real("aperture_minor_m", 0.0)
        if self.aperture_minor_m > self.aperture_major_m:
            raise BeamError(
                f"physical optics: aperture_minor_m = {self.aperture_minor_m} exceeds "
                f"aperture_major_m = {self.aperture_major_m}"
            )
        real("aperture_angle_deg")
        real("edge_taper_db", hi=0.0)
        real("x_star", -1.0, 1.0)
        real("y_star", -1.0, 1.0)
        real("grid_half_width_arcmin", 0.0)
        real("grid_step_arcmin", 0.0)
        if self.grid_step_arcmin > self.grid_half_width_arcmin:
            raise BeamError("physical optics: grid_step_arcmin exceeds grid_half_width_arcmin")
        n = self.aperture_samples
        if isinstance(n, bool) or not isinstance(n, int) or n < 16:
            raise BeamError(
                f"physical optics: aperture_samples must be an integer >= 16, got {n!r}"
            )
        z = dict(self.zernike_waves)
        for k, c in z.items():
            if k not in ZERNIKE_TERMS:
                raise BeamError(
                    f"physical optics: unknown Zernike term {k!r}; known: {sorted(ZERNIKE_TERMS)}"
                )
            if isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c):
                raise BeamError(f"physical optics: zernike_waves.{k} must be a number, got {c!r}")
            z[k] = float(c)
        object.__setattr__(self, "zernike_waves", z)
        off = tuple(self.beam_offset_arcmin)
        if len(off) != 2 or not all(
            isinstance(o, int | float) and not isinstance(o, bool) and math.isfinite(o) for o in off
        ):
            raise BeamError(
                "physical optics: beam_offset_arcmin must be two numbers, "
                f"got {self.beam_offset_arcmin!r}"
            )
        object.__setattr__(self, "beam_offset_arcmin", (float(off[0]), float(off[1])))

    @property
    def wavelength_m(self) -> float:
        """Wavelength (m)."""
        return SPEED_OF_LIGHT_KM_S * 1e3 / (self.frequency_ghz * 1e9)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (the TOML keys).

        Returns
        -------
        dict
            Every parameter, with ``zernike_waves`` a dict and ``beam_offset_arcmin`` a list.
        """
        d = asdict(self)
        d["zernike_waves"] = dict(self.zernike_waves)
        d["beam_offset_arcmin"] = list(self.beam_offset_arcmin)
        return d

    @classmethod
    def from_mapping(
        cls, data: Mapping[str, Any], *, source: str = "physical optics"
    ) -> PhysicalOptics:
        """Build from a ``[physical_optics]`` table through the one config schema.

        Parameters
        ----------
        data : mapping
            The table; unknown keys and values of the wrong type are refused.
        source : str
            The file (or description) named in the messages.

        Returns
        -------
        PhysicalOptics
            The parameters.

        Raises
        ------
        ScenarioError
            An unknown key, a wrong type or a non-physical value, naming ``source``.
        """
        try:
            return build(cls, dict(data), "physical_optics", source)
        except BeamError as exc:
            raise ScenarioError(f"{source}: {exc}") from None


def load_physical_optics(path: str | os.PathLike) -> PhysicalOptics:
    """Read `PhysicalOptics` parameters from a TOML file (table ``[physical_optics]``).

    Parameters
    ----------
    path : path-like
        The beam file: a ``[physical_optics]`` table and an optional ``description``.

    Returns
    -------
    PhysicalOptics
        The parameters.

    Raises
    ------
    ScenarioError
        The file cannot be read, is not TOML, lacks the table, or has unknown keys or
        wrong values; the message names the file.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"cannot read beam file {path}: {exc.strerror or exc}") from None
    data = parse_toml(text, str(path))
    table = data.get("physical_optics")
    require(isinstance(table, dict), f"{path}: missing table [physical_optics]")
    reject_unknown(data, ("physical_optics", "description"), str(path))
    return PhysicalOptics.from_mapping(table, source=str(path))


def aperture_field(po: PhysicalOptics, x_m, y_m) -> np.ndarray:
    """Complex aperture field at aperture coordinates (X, Y) in metres (0 outside).

    Gaussian amplitude taper ``exp(-alpha rho^2)`` times ``exp(i phase)``, phase the
    Zernike sum plus the `beam_offset_arcmin` linear phase; without the ``(x*, y*)``
    carrier phase (see the module notes).
    """
    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    a, b = 0.5 * po.aperture_major_m, 0.5 * po.aperture_minor_m
    beta = math.radians(po.aperture_angle_deg)
    cb, sb = math.cos(beta), math.sin(beta)
    p = (cb * x + sb * y) / a
    q = (-sb * x + cb * y) / b
    # back to axes along x_T, y_T: the unit disc keeps the telescope orientation
    xn, yn = cb * p - sb * q, sb * p + cb * q
    rho2 = xn * xn + yn * yn
    inside = rho2 <= 1.0
    rho = np.sqrt(rho2)
    theta = np.arctan2(yn, xn)
    phase = np.zeros_like(rho)
    for name, c in po.zernike_waves.items():
        if c:
            phase += 2.0 * math.pi * c * zernike(name, rho, theta)
    k = 2.0 * math.pi / po.wavelength_m
    du, dv = (o * RAD_PER_ARCMIN for o in po.beam_offset_arcmin)
    phase += k * (du * x + dv * y)
    amp = np.exp(-edge_taper_alpha(po.edge_taper_db) * rho2)
    return np.where(inside, amp * np.exp(1j * phase), 0.0)


def physical_optics_beam(po: PhysicalOptics, *, method: str = "cubic") -> GridBeam:
    """Compute the beam of `po` by zero-padded FFT and return it as a `GridBeam`.

    The FFT length M and aperture step dX are chosen so that the far-field step
    ``lambda / (M dX)`` equals ``grid_step_arcmin`` exactly, with at least
    ``aperture_samples`` samples across the aperture. The 2-D transform is done as two
    1-D transforms, keeping only the output rows/columns inside the grid.

    ``meta`` holds the parameters, the FFT size, and ``omega_total_sr``: the solid
    angle of the whole pattern, ``lambda^2 sum|A|^2 dX^2 / max|E|^2`` (Parseval), so
    ``1 - omega_main_sr / omega_total_sr`` is the power outside the grid.
    """
    from scipy import fft as sfft

    lam = po.wavelength_m
    step = po.grid_step_arcmin * RAD_PER_ARCMIN
    n_half = int(math.ceil(po.grid_half_width_arcmin / po.grid_step_arcmin - 1e-9))
    dx_max = po.aperture_major_m / po.aperture_samples
    m = sfft.next_fast_len(int(math.ceil(lam / (step * dx_max))))
    m = max(m, sfft.next_fast_len(2 * n_half + 2))
    dx = lam / (m * step)
    a, b = 0.5 * po.aperture_major_m, 0.5 * po.aperture_minor_m
    beta = math.radians(po.aperture_angle_deg)
    ext_x = math.hypot(a * math.cos(beta), b * math.sin(beta))
    ext_y = math.hypot(a * math.sin(beta), b * math.cos(beta))
    nx = 2 * int(math.ceil(ext_x / dx)) + 1
    ny = 2 * int(math.ceil(ext_y / dx)) + 1
    if max(nx, ny) > m:
        raise BeamError("physical optics: aperture grid exceeds the FFT length (step too coarse)")
    xs = dx * (np.arange(nx) - (nx - 1) / 2)
    ys = dx * (np.arange(ny) - (ny - 1) / 2)
    amp = aperture_field(po, xs[:, None], ys[None, :])
    # E(u_k) = sum_n A_n exp(-2 pi i k n / M) up to a phase factor (the aperture starts
    # at X_0, not 0), which |E|^2 does not see.
    idx = np.arange(-n_half, n_half + 1) % m
    e1 = sfft.fft(amp, n=m, axis=0)[idx, :]
    e2 = sfft.fft(e1, n=m, axis=1)[:, idx]
    power = np.abs(e2) ** 2
    axis = step * np.arange(-n_half, n_half + 1, dtype=np.float64)
    pmax = float(power.max())
    pmax *= math.exp(_peak_fit(power / pmax)[4])  # the peak as GridBeam normalises it
    omega_total = lam**2 * float(np.sum(np.abs(amp) ** 2)) / (dx**2 * pmax)
    meta = {
        "model": "physical_optics",
        "parameters": po.to_dict(),
        "fft_size": m,
        "aperture_step_m": dx,
        "omega_total_sr": omega_total,
    }
    return GridBeam(axis, axis.copy(), power, po.x_star, po.y_star, method, meta)
