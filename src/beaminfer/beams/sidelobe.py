"""The sidelobe fraction from a beam model: f_sl = 1 - Omega_main / Omega_4pi.

The T_b budget needs the power outside the main beam, ``Omega_4pi = Omega_main /
(1 - f_sl)``. This module computes f_sl from the beam itself, for

- a tabulated beam (`GridBeam`: a physical-optics beam or a GRASP grid), where
  Omega_main is the grid sum inside the main-beam boundary and Omega_4pi is the whole
  pattern's integral: for a physical-optics beam its Parseval total (the aperture
  power, ``meta["omega_total_sr"]``, which includes what falls outside the grid); for
  a GRASP grid the grid's own sum, which misses what lies beyond the grid (give that
  fraction as ``beyond``);
- a full 4 pi pattern of the straylight study (`ParametricPattern`, `GraspCut`:
  anything with ``main_beam_fraction(theta_max_rad)``).

The main-beam boundary (stated in every result): a circle of radius ``radius_fwhm``
times the beam's FWHM (default 2.5, the radius the straylight study's
``main_beam_fraction`` uses) around the beam peak, or a radius in arcmin, or the
``contour_db`` contour connected to the peak (`main_lobe_mask`). For a tabulated beam
both integrals are taken on the direction-cosine plane (``du dv``): in the scalar
Fraunhofer model the power per ``du dv`` is ``|E|^2`` (Parseval), so their ratio is
the fraction of the radiated power inside the boundary.

The uncertainty comes from the beam model: finite-difference sensitivities of f_sl
to the model's parameters times their assumed 1-sigma errors (physical optics: the
edge taper and the Zernike coefficients; 4 pi patterns: a common shift of every
sidelobe level in dB), added in quadrature. The errors are inputs: the defaults
(:data:`PO_PARAMETER_ERRORS`, :data:`PATTERN_LEVEL_ERROR_DB`) are stated assumptions,
not measurements; pass your own.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.constants import ARCMIN_PER_RAD, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.instrument.grid_beam import GridBeam, gaussian_fit, main_lobe_mask
from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam

__all__ = [
    "PATTERN_LEVEL_ERROR_DB",
    "PO_PARAMETER_ERRORS",
    "RADIUS_FWHM",
    "SidelobeFraction",
    "SidelobeError",
    "beam_model_from_tod_attrs",
    "grid_sidelobe_fraction",
    "pattern_sidelobe_fraction",
    "physical_optics_sidelobe_fraction",
    "sidelobe_from_beam_model",
]

#: Default main-beam radius in units of the beam's FWHM.
RADIUS_FWHM = 2.5
#: What a tabulated beam's whole pattern is (:func:`grid_sidelobe_fraction`).
WHOLE_PATTERNS = ("model", "grid")
#: Assumed 1-sigma errors of a physical-optics model's parameters: edge taper (dB) and,
#: for every Zernike term the model has, its coefficient (waves rms).
PO_PARAMETER_ERRORS = {"edge_taper_db": 1.0, "zernike_waves": 0.01}
#: Assumed 1-sigma error (dB) of a 4 pi pattern's sidelobe levels, shifted together.
PATTERN_LEVEL_ERROR_DB = 3.0


class SidelobeError(BeamInferError):
    """The sidelobe fraction cannot be computed from the beam given."""


@dataclass(frozen=True)
class SidelobeFraction:
    """f_sl of a beam model and what it was computed from.

    Attributes
    ----------
    f_sl : float
        1 - Omega_main / Omega_4pi.
    f_sl_err : float
        1-sigma error from the beam model's parameters (0 where none was propagated).
    omega_main_sr, omega_4pi_sr : float
        The two integrals (direction-cosine plane for tabulated beams; sphere for 4 pi
        patterns, peak-normalised).
    boundary : str
        The main-beam boundary, in words (e.g. "r <= 2.5 FWHM = 82.9' around the peak").
    source : str
        The beam model.
    terms : dict
        The error's terms: parameter -> its f_sl change (1 sigma).
    """

    f_sl: float
    f_sl_err: float
    omega_main_sr: float
    omega_4pi_sr: float
    boundary: str
    source: str
    terms: dict = dataclasses.field(default_factory=dict)

    @property
    def rel_err(self) -> float:
        """f_sl_err / f_sl (0 when f_sl is 0)."""
        return self.f_sl_err / self.f_sl if self.f_sl > 0 else 0.0

    def to_dict(self) -> dict:
        """Plain-dict form (JSON)."""
        return {**dataclasses.asdict(self), "rel_err": self.rel_err}


def _boundary(
    beam: GridBeam, radius_fwhm: float | None, radius_arcmin: float | None, contour_db
) -> tuple[np.ndarray, str]:
    given = [v is not None for v in (radius_fwhm, radius_arcmin, contour_db)]
    if sum(given) > 1:
        raise SidelobeError("give at most one of radius_fwhm, radius_arcmin, contour_db")
    if contour_db is not None:
        mask = main_lobe_mask(beam, float(contour_db))
        return mask, f"the {contour_db:g} dB contour connected to the peak"
    if radius_arcmin is None:
        k = RADIUS_FWHM if radius_fwhm is None else float(radius_fwhm)
        if not k > 0:
            raise SidelobeError(f"radius_fwhm must be > 0, got {radius_fwhm}")
        fwhm = gaussian_fit(beam).fwhm_rad * ARCMIN_PER_RAD
        radius_arcmin = k * fwhm
        text = f"r <= {k:g} FWHM = {radius_arcmin:.1f}' around the peak (FWHM {fwhm:.2f}')"
    else:
        text = f"r <= {float(radius_arcmin):g}' around the peak"
    r = float(radius_arcmin) * RAD_PER_ARCMIN
    if not r > 0:
        raise SidelobeError(f"main-beam radius must be > 0, got {radius_arcmin}")
    u0, v0 = beam.peak_offset()
    half = min(-beam.u_rad[0] + u0, beam.u_rad[-1] - u0, -beam.v_rad[0] + v0, beam.v_rad[-1] - v0)
    if r > half:
        raise SidelobeError(
            f"main-beam radius {r * ARCMIN_PER_RAD:.1f}' exceeds the grid "
            f"({half * ARCMIN_PER_RAD:.1f}' from the peak to its nearest edge)"
        )
    r2 = (beam.u_rad[:, None] - u0) ** 2 + (beam.v_rad[None, :] - v0) ** 2
    return r2 <= r * r, text


def grid_sidelobe_fraction(
    beam: GridBeam,
    *,
    omega_4pi_sr: float | None = None,
    beyond: float = 0.0,
    radius_fwhm: float | None = None,
    radius_arcmin: float | None = None,
    contour_db: float | None = None,
    whole_pattern: str = "model",
) -> SidelobeFraction:
    """f_sl of a tabulated beam (no error propagated: see the physical-optics function).

    Parameters
    ----------
    beam : GridBeam
        The beam (peak 1).
    omega_4pi_sr : float, optional
        The whole pattern's integral (plane, peak-normalised). Default: the physical-optics
        Parseval total ``meta["omega_total_sr"]`` where present, else the grid's own sum.
    beyond : float
        Fraction of the power beyond ``omega_4pi_sr`` (a GRASP grid's far sidelobes; a
        simulated grid beam's ``beam.sidelobe_fraction``): Omega_4pi = omega / (1 - beyond).
    radius_fwhm, radius_arcmin, contour_db : float, optional
        The main-beam boundary (at most one; default ``radius_fwhm`` = :data:`RADIUS_FWHM`).
    whole_pattern : {"model", "grid"}
        Where ``omega_4pi_sr`` is not given: ``"model"`` takes the physical-optics
        Parseval total where the beam has one (the real pattern, including what falls
        outside the grid), ``"grid"`` the grid's own sum (the pattern beaminfer's
        simulator normalises to: :func:`beam_model_from_tod_attrs`).

    Returns
    -------
    SidelobeFraction
        ``f_sl_err`` 0.
    """
    if not (0.0 <= beyond < 1.0):
        raise SidelobeError(f"beyond must lie in [0, 1), got {beyond}")
    if whole_pattern not in WHOLE_PATTERNS:
        raise SidelobeError(f"whole_pattern must be one of {WHOLE_PATTERNS}, got {whole_pattern!r}")
    mask, text = _boundary(beam, radius_fwhm, radius_arcmin, contour_db)
    cell = beam.du_rad * beam.dv_rad
    om_main = float(beam.power[mask].sum()) * cell
    total = omega_4pi_sr
    if total is None and whole_pattern == "model":
        total = beam.meta.get("omega_total_sr")
    total = float(beam.power.sum()) * cell if total is None else float(total)
    if not (total > 0 and math.isfinite(total)):
        raise SidelobeError(f"omega_4pi_sr must be a finite number > 0, got {total}")
    om4 = total / (1.0 - beyond)
    if om_main > om4 * (1.0 + 1e-9):
        raise SidelobeError(
            f"the main beam ({om_main:.4g} sr) exceeds the whole pattern ({om4:.4g} sr)"
        )
    source = str(beam.meta.get("source", beam.meta.get("model", "grid beam")))
    return SidelobeFraction(max(0.0, 1.0 - om_main / om4), 0.0, om_main, om4, text, source)


def physical_optics_sidelobe_fraction(
    po,
    *,
    errors: Mapping[str, float] | None = None,
    beyond: float = 0.0,
    radius_fwhm: float | None = None,
    radius_arcmin: float | None = None,
    contour_db: float | None = None,
    source: str = "physical optics",
    whole_pattern: str = "model",
) -> SidelobeFraction:
    """f_sl of a physical-optics beam and its error from the model's parameters.

    Parameters
    ----------
    po : beaminfer.instrument.physical_optics.PhysicalOptics
        The beam model.
    errors : mapping, optional
        1-sigma errors: ``edge_taper_db`` (dB), ``zernike_waves`` (waves rms, applied to
        every Zernike term of the model), or a Zernike term by name (overrides). Default
        :data:`PO_PARAMETER_ERRORS`. Each enters through a central difference of f_sl.
    beyond, radius_fwhm, radius_arcmin, contour_db
        As in :func:`grid_sidelobe_fraction`; the boundary is fixed at the nominal
        beam's (a radius in arcmin) while the parameters vary.
    source : str
        Names the model in the result.
    whole_pattern : {"model", "grid"}
        As in :func:`grid_sidelobe_fraction` (``"model"``: the Parseval total).

    Returns
    -------
    SidelobeFraction
        With ``terms`` the f_sl change of each parameter's 1 sigma.
    """
    nominal = physical_optics_beam(po)
    res = grid_sidelobe_fraction(
        nominal,
        beyond=beyond,
        radius_fwhm=radius_fwhm,
        radius_arcmin=radius_arcmin,
        contour_db=contour_db,
        whole_pattern=whole_pattern,
    )
    if contour_db is None:  # hold the boundary where the nominal beam puts it
        fixed = {"radius_arcmin": _radius_arcmin(nominal, radius_fwhm, radius_arcmin)}
    else:
        fixed = {"contour_db": contour_db}
    errs = dict(PO_PARAMETER_ERRORS if errors is None else errors)
    steps = {}
    if errs.get("edge_taper_db"):
        steps["edge_taper_db"] = float(errs["edge_taper_db"])
    z_default = errs.get("zernike_waves", 0.0)
    for name in po.zernike_waves:
        s = float(errs.get(name, z_default))
        if s:
            steps[name] = s
    terms = {}
    for name, s in steps.items():
        f = []
        for sign in (1.0, -1.0):
            if name == "edge_taper_db":
                p = dataclasses.replace(po, edge_taper_db=min(po.edge_taper_db + sign * s, -0.1))
            else:
                z = {**po.zernike_waves, name: po.zernike_waves[name] + sign * s}
                p = dataclasses.replace(po, zernike_waves=z)
            beam = physical_optics_beam(p)
            f.append(
                grid_sidelobe_fraction(
                    beam, beyond=beyond, whole_pattern=whole_pattern, **fixed
                ).f_sl
            )
        terms[name] = 0.5 * (f[0] - f[1])
    err = math.sqrt(sum(t * t for t in terms.values()))
    return dataclasses.replace(res, f_sl_err=err, terms=terms, source=source)


def _radius_arcmin(beam: GridBeam, radius_fwhm, radius_arcmin) -> float:
    if radius_arcmin is not None:
        return float(radius_arcmin)
    k = RADIUS_FWHM if radius_fwhm is None else float(radius_fwhm)
    return k * gaussian_fit(beam).fwhm_rad * ARCMIN_PER_RAD


def pattern_sidelobe_fraction(
    pattern,
    *,
    level_error_db: float = PATTERN_LEVEL_ERROR_DB,
    radius_fwhm: float | None = None,
    theta_max_rad: float | None = None,
    source: str | None = None,
) -> SidelobeFraction:
    """f_sl of a full 4 pi pattern of the straylight study, with its level error.

    Parameters
    ----------
    pattern : ParametricPattern or GraspCut
        Anything with ``integral_4pi()`` and ``main_beam_fraction(theta_max_rad)``; a
        ``scaled(delta_db)`` method (`ParametricPattern`) lets the sidelobe levels vary.
    level_error_db : float
        1-sigma error of the sidelobe levels, all shifted together (``pattern.scaled``).
    radius_fwhm, theta_max_rad : float, optional
        The main-beam boundary: ``radius_fwhm`` times the pattern's ``fwhm_arcmin`` (default
        :data:`RADIUS_FWHM`), or ``theta_max_rad`` (at most one).
    source : str, optional
        Names the pattern in the result.

    Returns
    -------
    SidelobeFraction
        On the sphere (theta from the beam axis).
    """
    if radius_fwhm is not None and theta_max_rad is not None:
        raise SidelobeError("give at most one of radius_fwhm, theta_max_rad")
    if theta_max_rad is None:
        fwhm = getattr(pattern, "fwhm_arcmin", None)
        k = RADIUS_FWHM if radius_fwhm is None else float(radius_fwhm)
        if fwhm is None:
            raise SidelobeError("the pattern has no fwhm_arcmin: give theta_max_rad")
        theta_max_rad = k * fwhm * RAD_PER_ARCMIN
        text = f"theta <= {k:g} FWHM = {theta_max_rad * ARCMIN_PER_RAD:.1f}' from the beam axis"
    else:
        text = f"theta <= {theta_max_rad * ARCMIN_PER_RAD:.1f}' from the beam axis"
    om4 = float(pattern.integral_4pi())
    frac = float(pattern.main_beam_fraction(theta_max_rad))
    terms = {}
    if level_error_db and hasattr(pattern, "scaled"):
        up = 1.0 - pattern.scaled(level_error_db).main_beam_fraction(theta_max_rad)
        down = 1.0 - pattern.scaled(-level_error_db).main_beam_fraction(theta_max_rad)
        terms["level_db"] = 0.5 * (up - down)
    err = math.sqrt(sum(t * t for t in terms.values()))
    name = source or type(pattern).__name__
    return SidelobeFraction(1.0 - frac, err, frac * om4, om4, text, name, terms)


# -- reading a beam model from the data -----------------------------------------------------------
def beam_model_from_tod_attrs(attrs: Mapping) -> dict | None:
    """The beam model a simulated TOD names, or None (a Gaussian beam, or none recorded).

    Parameters
    ----------
    attrs : mapping
        TOD attributes: ``grid_source`` and ``grid_model`` (written by the simulator for
        ``beam.kind = "grid"``), ``x_star_nominal``, ``y_star_nominal``, and
        ``sidelobe_fraction`` (for a grid beam: the power put beyond the pattern).

    Returns
    -------
    dict or None
        ``path``, ``model`` ("physical_optics" or "grasp"), ``x_star``, ``y_star``,
        ``beyond``, and ``whole_pattern`` = ``"grid"``: the simulator normalises a grid
        beam over the grid (Omega_4pi = grid integral / (1 - beyond)), so a
        physical-optics model's power beyond its grid (in its Parseval total) is not in
        the simulated data; f_sl must count the pattern the data were made with.
    """
    src = str(attrs.get("grid_source", "") or "")
    if not src or str(attrs.get("beam_kind", "grid")) != "grid":
        return None
    return {
        "path": src,
        "model": str(attrs.get("grid_model", "grasp")),
        "x_star": float(attrs["x_star_nominal"]) if "x_star_nominal" in attrs else None,
        "y_star": float(attrs["y_star_nominal"]) if "y_star_nominal" in attrs else None,
        "beyond": float(attrs.get("sidelobe_fraction", 0.0)),
        "whole_pattern": "grid",
    }


def sidelobe_from_beam_model(model: Mapping, **boundary) -> SidelobeFraction:
    """f_sl (and its error) of a beam model named by :func:`beam_model_from_tod_attrs`.

    A physical-optics TOML gives f_sl with its parameter error
    (:func:`physical_optics_sidelobe_fraction`); a GRASP grid gives f_sl with no error
    (its Omega_4pi is the grid sum over ``1 - beyond``).

    Parameters
    ----------
    model : mapping
        ``path``, ``model``, ``x_star``, ``y_star``, ``beyond``, optionally
        ``whole_pattern`` (default ``"model"``; see :func:`grid_sidelobe_fraction`).
    **boundary
        ``radius_fwhm``, ``radius_arcmin`` or ``contour_db``.

    Returns
    -------
    SidelobeFraction

    Raises
    ------
    SidelobeError
        The file is missing or not a beam.
    """
    path = Path(model["path"])
    if not path.is_file():
        raise SidelobeError(f"beam model file not found: {path}")
    centre = {k: model[k] for k in ("x_star", "y_star") if model.get(k) is not None}
    beyond = float(model.get("beyond", 0.0))
    whole = str(model.get("whole_pattern", "model"))
    if str(model.get("model")) == "physical_optics" or path.suffix.lower() == ".toml":
        po = dataclasses.replace(load_physical_optics(path), **centre)
        return physical_optics_sidelobe_fraction(
            po, beyond=beyond, source=str(path), whole_pattern=whole, **boundary
        )
    beam = GridBeam.from_grasp(path, **centre)
    return grid_sidelobe_fraction(beam, beyond=beyond, whole_pattern=whole, **boundary)
