"""The window of main beam plus sidelobes, the sidelobe power counted once.

With a fraction f_sl of the beam's power beyond a main-beam boundary and the whole beam
normalised over 4 pi, the window is

    B_l = (1 - f_sl) B_l(main) + f_sl B_l(sidelobes),

B_l(main) the window of the beam *inside* the boundary (renormalised, B_0 = 1) and
B_l(sidelobes) that of the power beyond it (B_0 = 1). The boundary must be the one f_sl
was computed with, and the main-beam window must stop at it: a fitted model whose beam
extends past the boundary (a Gauss-Hermite series out to 10 sigma_+) would otherwise
count the power it found there twice, once in B_l(main) and once in f_sl.

The boundary is the T_b budget's (:mod:`beaminfer.beams.sidelobe`): a circle of
:data:`~beaminfer.beams.sidelobe.RADIUS_FWHM` times the beam model's FWHM about
its peak on the direction-cosine plane. The beam model's power beyond it is exactly the
budget's (same cells, same sums); its window, like every window here, is symmetrised
about the centroid (docs/window.md). A posterior draw's beam is truncated at the same
radius about its own centroid, as an angle on the sky
(:func:`beaminfer.products.window.hermite.hermite_windows`): the model's beam has little
power out there (3e-5 for hermite8 on the 30 GHz beam), so the lune between the two circles
(the peak is 2.3' from the centroid) moves far less than that.

Two treatments of B_l(sidelobes):

- ``"beam model"``: where the beam model the budget took f_sl from is known (the grid or
  physical-optics beam the TOD names), B_l(sidelobes) is the window of that model's
  tabulated power beyond the boundary (the ducc0 transform of the grid with the main beam
  masked, :func:`grid_outside_window`), weighted by its share f_grid / f_sl of f_sl; the
  rest of f_sl, the model's power beyond the tabulated grid (a physical-optics model's
  Parseval total exceeds its grid's sum), has no tabulated pattern and is taken at
  window 0 for l >= 1;
- ``"far"``: f_sl given as a number only: all of it far sidelobes, B_l(sidelobes) = 0 for
  l >= 1 (B_l = (1 - f_sl) B_l(main)).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.beams.sidelobe import RADIUS_FWHM, grid_sidelobe_fraction
from beaminfer.constants import ARCMIN_PER_RAD
from beaminfer.errors import BeamInferError, WindowError
from beaminfer.instrument.grid_beam import GridBeam, gaussian_fit
from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam
from beaminfer.products.window.compute import check_lmax, grid_window

#: The treatments of B_l(sidelobes) (module docstring).
TREATMENTS = ("beam model", "far")
#: Relative tolerance of "the budget's f_sl is this beam model's".
FSL_MATCH_RTOL = 1e-9


@dataclass(frozen=True)
class SidelobeWindow:
    """B_l(sidelobes) and the main-beam boundary it belongs to.

    Attributes
    ----------
    treatment : str
        One of :data:`TREATMENTS`.
    f_sl : float
        The central sidelobe fraction this window was built for.
    bl : numpy.ndarray, shape (lmax + 1,)
        B_l(sidelobes), B_0 = 1.
    radius_rad : float or None
        The main-beam boundary: a sky radius about the centroid (None: no boundary, the
        ``"far"`` treatment, where the main-beam window is not truncated).
    f_grid : float or None
        The beam model's tabulated power beyond the boundary, as a fraction of its whole
        pattern (the budget's Omega_4pi).
    boundary : str
        The boundary in words.
    source : str
        Where B_l(sidelobes) came from.
    """

    treatment: str
    f_sl: float
    bl: np.ndarray
    radius_rad: float | None = None
    f_grid: float | None = None
    boundary: str = "none (the main-beam window is the model's whole beam)"
    source: str = "far-sidelobe approximation: B_l(sidelobes) = 0 for l >= 1"

    @property
    def f_beyond_grid(self) -> float | None:
        """f_sl - f_grid: the part of f_sl taken at window 0 for l >= 1 (None: far)."""
        return None if self.f_grid is None else self.f_sl - self.f_grid

    def record(self, rel_error: float) -> dict:
        """The JSON record of the treatment (window.json ``settings.sidelobes``).

        Parameters
        ----------
        rel_error : float
            1-sigma relative error of f_sl (drawn per posterior draw).

        Returns
        -------
        dict
        """
        picks = [ell for ell in (1, 10, 30, 50, 100) if ell < self.bl.size]
        return {
            "treatment": self.treatment,
            "formula": "B_l = (1 - f_sl) B_l(main, truncated) + f_sl B_l(sidelobes)",
            "f_sl": self.f_sl,
            "f_sl_rel_error": float(rel_error),
            "f_sl_sd": float(rel_error) * self.f_sl,
            "boundary": self.boundary,
            "radius_arcmin": None if self.radius_rad is None else self.radius_rad * ARCMIN_PER_RAD,
            "source": self.source,
            "f_grid": self.f_grid,
            "f_beyond_grid": self.f_beyond_grid,
            "bl_sidelobes": {str(ell): float(self.bl[ell]) for ell in picks},
        }


def far_sidelobes(f_sl: float, lmax: int) -> SidelobeWindow:
    """The far-sidelobe treatment: B_l(sidelobes) = 0 for l >= 1.

    Parameters
    ----------
    f_sl : float
        The central sidelobe fraction.
    lmax : int
        Largest multipole.

    Returns
    -------
    SidelobeWindow
    """
    bl = np.zeros(check_lmax(lmax) + 1)
    bl[0] = 1.0
    return SidelobeWindow("far", float(f_sl), bl)


def grid_outside_window(
    beam, lmax: int, radius_rad: float, *, centre="centroid", oversample: int = 2, nphi: int = 256
) -> tuple[np.ndarray, float]:
    """The window of a tabulated beam's power beyond the budget's main-beam circle.

    The region is the budget's (:func:`beaminfer.beams.sidelobe.grid_sidelobe_fraction`):
    the grid cells whose direction-cosine offset from the beam's peak exceeds
    ``radius_rad``. Its window is the ducc0 transform of
    :func:`beaminfer.products.window.compute.grid_window` (the same Gauss-Legendre grid
    about the same centre, the centroid by default) of the beam with everything inside the
    circle set to zero.

    Parameters
    ----------
    beam : beaminfer.instrument.grid_beam.GridBeam
        The tabulated power pattern.
    lmax : int
        Largest multipole.
    radius_rad : float
        The main-beam radius about the peak (direction-cosine plane).
    centre : {"centroid", "peak"} or (float, float)
        The point the window is symmetrised about
        (:func:`~beaminfer.products.window.compute.grid_window`).
    oversample, nphi : int
        As :func:`~beaminfer.products.window.compute.grid_window`.

    Returns
    -------
    tuple
        (B_l of the outside power, B_0 = 1; that power's fraction of the grid's sum on the
        plane, as the budget integrates).

    Raises
    ------
    WindowError
        A radius that leaves no power outside it, or not > 0.
    """
    lmax = check_lmax(lmax)
    if not (math.isfinite(radius_rad) and radius_rad > 0):
        raise WindowError(f"main-beam radius must be > 0, got {radius_rad!r}")
    up, vp = beam.peak_offset()
    r2 = (beam.u_rad[:, None] - up) ** 2 + (beam.v_rad[None, :] - vp) ** 2
    frac = float(beam.power[r2 > radius_rad**2].sum() / beam.power.sum())
    if not frac > 0:
        raise WindowError(
            f"no power beyond {radius_rad * ARCMIN_PER_RAD:.1f}' of the beam's peak in the grid"
        )
    bl = grid_window(
        beam, lmax, centre=centre, oversample=oversample, nphi=nphi, outside_peak_rad=radius_rad
    )
    return bl, frac


def model_grid(beam_model: Mapping):
    """The tabulated beam of a beam model named as the TOD names it.

    Parameters
    ----------
    beam_model : mapping
        ``path``, ``model`` ("physical_optics" or "grasp"), ``x_star``, ``y_star``
        (:func:`beaminfer.beams.sidelobe.beam_model_from_tod_attrs`).

    Returns
    -------
    beaminfer.instrument.grid_beam.GridBeam
        The nominal beam, as the budget's f_sl was computed from it.

    Raises
    ------
    WindowError
        The file is missing.
    """
    path = Path(str(beam_model["path"]))
    if not path.is_file():
        raise WindowError(f"beam model file not found: {path}")
    centre = {k: beam_model[k] for k in ("x_star", "y_star") if beam_model.get(k) is not None}
    if str(beam_model.get("model")) == "physical_optics" or path.suffix.lower() == ".toml":
        po = dataclasses.replace(load_physical_optics(path), **centre)
        return physical_optics_beam(po)
    return GridBeam.from_grasp(path, **centre)


def model_sidelobes(
    beam_model: Mapping, lmax: int, f_sl: float, *, radius_fwhm: float | None = None
) -> SidelobeWindow:
    """B_l(sidelobes) from the beam model the budget took f_sl from.

    Parameters
    ----------
    beam_model : mapping
        As :func:`model_grid`, with ``beyond`` (the power put beyond the pattern) and
        optionally ``omega_4pi_sr``, the whole pattern's plane integral where it is not
        the model's own (default: a physical-optics model's Parseval total, a GRASP
        grid's sum; :func:`beaminfer.beams.sidelobe.grid_sidelobe_fraction`),
        and ``whole_pattern`` (``"grid"`` for a simulated TOD's model: its grid's sum).
    lmax : int
        Largest multipole.
    f_sl : float
        The budget's central f_sl; it must be this model's (to :data:`FSL_MATCH_RTOL`),
        computed with the default boundary.
    radius_fwhm : float, optional
        The boundary in FWHM (default the budget's
        :data:`~beaminfer.beams.sidelobe.RADIUS_FWHM`).

    Returns
    -------
    SidelobeWindow
        The ``"beam model"`` treatment.

    Raises
    ------
    BeamInferError
        The model cannot be read, or its f_sl is not ``f_sl`` (then the budget's f_sl did
        not come from it).
    """
    k = RADIUS_FWHM if radius_fwhm is None else float(radius_fwhm)
    grid = model_grid(beam_model)
    beyond = float(beam_model.get("beyond", 0.0) or 0.0)
    omega = beam_model.get("omega_4pi_sr")
    res = grid_sidelobe_fraction(
        grid,
        beyond=beyond,
        radius_fwhm=k,
        omega_4pi_sr=None if omega is None else float(omega),
        whole_pattern=str(beam_model.get("whole_pattern", "model")),
    )
    if not math.isclose(res.f_sl, float(f_sl), rel_tol=FSL_MATCH_RTOL, abs_tol=1e-15):
        raise WindowError(
            f"f_sl = {f_sl:.6g} is not the beam model's ({res.f_sl:.6g}, {res.boundary}): "
            "it did not come from this model"
        )

    fwhm_rad = gaussian_fit(grid).fwhm_rad
    radius = k * fwhm_rad
    bl_out, frac = grid_outside_window(grid, lmax, radius)
    f_grid = frac * grid.omega_main_sr / res.omega_4pi_sr  # of the whole pattern
    bl = (f_grid / float(f_sl)) * bl_out if f_sl > 0 else np.zeros_like(bl_out)
    bl[0] = 1.0
    fwhm_arcmin = fwhm_rad * ARCMIN_PER_RAD
    boundary = (
        f"radius {radius * ARCMIN_PER_RAD:.1f}' = {k:g} FWHM (FWHM {fwhm_arcmin:.2f}'), the "
        f"budget's ({res.boundary}): the beam model's grid masked inside it about its peak; "
        "each posterior draw's main beam truncated at that sky radius about its own centroid"
    )
    source = (
        f"the beam model {beam_model['path']}: the ducc0 transform of its grid beyond the "
        f"boundary (f_grid = {f_grid:.3g} of its power), the rest of f_sl, beyond the grid "
        f"({float(f_sl) - f_grid:.3g}), at window 0 for l >= 1"
    )
    return SidelobeWindow("beam model", float(f_sl), bl, radius, f_grid, boundary, source)


def sidelobe_treatment(
    f_sl: float, lmax: int, beam_model: Mapping | None = None
) -> tuple[SidelobeWindow, str | None]:
    """The treatment for a window with f_sl: the beam model's where it gives f_sl, else far.

    Parameters
    ----------
    f_sl : float
        The central sidelobe fraction.
    lmax : int
        Largest multipole.
    beam_model : mapping, optional
        The beam model the data name (:func:`model_sidelobes`).

    Returns
    -------
    tuple
        (:class:`SidelobeWindow`, a note when the beam model was given but not used).
    """
    if beam_model is None:
        return far_sidelobes(f_sl, lmax), None
    try:
        return model_sidelobes(beam_model, lmax, f_sl), None
    except BeamInferError as exc:
        return far_sidelobes(f_sl, lmax), (
            f"sidelobes: the beam model was not used ({exc}); far-sidelobe approximation"
        )


def gaussian_truncation_bound(sigma_plus_rad, radius_rad: float) -> float:
    """An upper bound on |B_l(truncated) - B_l| of Gaussians cut at ``radius_rad``.

    The power of an elliptical Gaussian beyond a circle of radius R about its centre is at
    most exp(-R^2 / (2 sigma_+^2)) = f_t; truncating and renormalising changes B_l by
    f_t (B_l - B_l(tail)) / (1 - f_t), at most 2 f_t / (1 - f_t).

    Parameters
    ----------
    sigma_plus_rad : array_like
        The major-axis sky dispersions of the draws.
    radius_rad : float
        The truncation radius.

    Returns
    -------
    float
        The bound for the widest draw.
    """
    f_t = math.exp(-0.5 * (radius_rad / float(np.max(sigma_plus_rad))) ** 2)
    return 2.0 * f_t / (1.0 - f_t)
