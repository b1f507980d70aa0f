"""The one window pipeline: read -> sidelobes -> draw windows -> combine -> truth -> result.

Every window product (one model's posterior, the stacked mixture of alternative models,
their envelope) runs the same steps; only the *combine step* differs:

1. check the options (lmax, n_modes, the sidelobe options) and read the posteriors'
   beam draws (:func:`~beaminfer.products.window.read.read_window_draws`);
2. weigh the models (stacking only) and refuse an lmax too small for any model that enters;
3. set up the sidelobe treatment (:func:`sidelobe_setup`);
4. the combine step draws each model's B_l and reduces them to one
   :class:`~beaminfer.products.window.compute.WindowStats` (:class:`SingleModel` here;
   :class:`~beaminfer.products.combine.stacking.StackedModels` and
   :class:`~beaminfer.products.combine.envelope.EnvelopeModels` above);
5. the input beam's window where the posterior embeds its scenario, the truth check;
6. one typed :class:`WindowResult`, which
   :func:`~beaminfer.products.window.output.write_window` writes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from beaminfer.config.scenario import embedded_scenario
from beaminfer.errors import BeamInferError
from beaminfer.products.window.compute import (
    BANDS,
    BL2_FLOOR,
    SIMULTANEOUS_RULE,
    WindowError,
    WindowStats,
    beam_window,
    check_lmax,
    draw_windows,
    needed_lmax,
    shape_coordinates,
    sidelobe_draws,
    sky_sigmas,
    window_stats,
    with_sidelobes,
)
from beaminfer.products.window.hermite import centroid_offsets
from beaminfer.products.window.memory import check_window_memory
from beaminfer.products.window.read import WindowDraws, input_beam, read_window_draws
from beaminfer.products.window.sidelobes import gaussian_truncation_bound, sidelobe_treatment

DEFINITION = (
    "azimuthally symmetrised beam: B_l = b_l0 sqrt(4 pi/(2l+1)) / (sqrt(4 pi) b_00), B_0 = 1"
)
CENTRE = (
    "symmetrised about the beam's centroid (first moment); a Gaussian's centroid is its "
    "centre (x*, y*); the map's pointing must be the centroid for this window to apply"
)
METHODS = {
    "gaussian": "closed form, ive(0, L (s+^2 - s-^2)/4) exp(-L s-^2/2), L = l (l + 1)",
    "hermite": "Gaussian times its Gauss-Hermite series on a polar grid about the "
    "centroid, azimuthal mean, Hankel transform at k = sqrt(l (l + 1)) (flat sky)",
}
PROJECTION = "Eq. 1 direction-cosine beam mapped to the sky tangent plane at (x*, y*)"
SIDELOBE_APPROXIMATION = (
    "B_l = (1 - f_sl) B_l(main) for l >= 1, B_0 = 1: far-sidelobe window taken as zero "
    "for l >= 1 (exact at high l, low by <= f_sl B_l(far) at l below ~20)"
)


def sidelobe_setup(draws_list, lmax: int, sidelobe_fraction, sidelobe_rel_error, sidelobe_beam):
    """The sidelobe treatment of a window and its record (settings, notes).

    Parameters
    ----------
    draws_list : sequence of WindowDraws
        The posteriors windowed (for the Gaussian truncation bound).
    lmax : int
        Largest multipole.
    sidelobe_fraction, sidelobe_rel_error : float or None
        f_sl and its relative error (None: main beam only).
    sidelobe_beam : mapping or None
        The beam model f_sl came from
        (:func:`beaminfer.products.window.sidelobes.model_sidelobes`); None: far sidelobes.

    Returns
    -------
    tuple
        (:class:`~beaminfer.products.window.sidelobes.SidelobeWindow` or None, the
        ``settings`` entries, notes).

    Raises
    ------
    WindowError
        ``sidelobe_beam`` or ``sidelobe_rel_error`` without ``sidelobe_fraction``.
    """
    if sidelobe_fraction is None:
        if sidelobe_rel_error is not None:
            raise WindowError("sidelobe_rel_error needs sidelobe_fraction")
        if sidelobe_beam is not None:
            raise WindowError("sidelobe_beam needs sidelobe_fraction")
        return None, {"sidelobe_approximation": None, "sidelobes": None}, []
    rel = 0.0 if sidelobe_rel_error is None else float(sidelobe_rel_error)
    side, note = sidelobe_treatment(float(sidelobe_fraction), lmax, sidelobe_beam)
    record = side.record(rel)
    notes = [] if note is None else [note]
    if side.radius_rad is not None:
        gauss = [d for d in draws_list if not d.order]
        if gauss:
            sp = np.concatenate(
                [
                    sky_sigmas(
                        d.sigma_arcmin,
                        d.r,
                        d.eps_deg,
                        float(np.mean(d.x_star)),
                        float(np.mean(d.y_star)),
                    )[0]
                    for d in gauss
                ]
            )
            bound = gaussian_truncation_bound(sp, side.radius_rad)
            record["gaussian_truncation_bound"] = bound
            notes.append(
                "sidelobes: the Gaussian closed form is not truncated at the boundary: "
                f"|B_l(truncated) - B_l| <= {bound:.2g}"
            )
    text = SIDELOBE_APPROXIMATION if side.treatment == "far" else side.source
    where = "" if side.radius_rad is None else f", main beam inside the {side.boundary}"
    notes.append(
        f"sidelobes ({side.treatment}): B_l = (1 - f_sl) B_l(main) + f_sl B_l(sidelobes), "
        f"f_sl = {side.f_sl:.3g} +- {100 * rel:.3g} %{where}; B_l(sidelobes): {text}"
    )
    return side, {"sidelobe_approximation": text, "sidelobes": record}, notes


def truth_check(truth, stats) -> dict:
    """The multipoles up to ``stats.l_floor`` where the input B_l^2 is outside each band.

    Parameters
    ----------
    truth : numpy.ndarray or None
        The input beam's B_l.
    stats : WindowStats
        The bands.

    Returns
    -------
    dict
        ``available``, ``checked_up_to_l``, ``outside_68``, ``outside_95`` and
        ``outside_simultaneous_95`` (lists of l; the last the simultaneous 95 % band's).
    """
    if truth is None:
        return {"available": False}
    t2, q, upto = truth[: stats.l_floor + 1] ** 2, stats.bl2, stats.l_floor
    out = {"available": True, "checked_up_to_l": upto}
    for key, lo_key, hi_key in [(n, f"lo{n}", f"hi{n}") for n, _, _ in BANDS] + [
        ("simultaneous_95", "slo95", "shi95")
    ]:
        lo, hi = q[lo_key][: upto + 1], q[hi_key][: upto + 1]
        miss = np.nonzero((t2 < lo) | (t2 > hi))[0]
        out[f"outside_{key}"] = [int(x) for x in miss]
    return out


def lmax_note(draws, lmax: int) -> str | None:
    """A note where lmax is below the l at which the median draw's B_l^2 reaches 1e-3.

    The user's lmax is the user's: the window is written to it all the same, and
    ``window.json`` says where (or that not by lmax) B_l^2 reaches the floor.

    Parameters
    ----------
    draws : WindowDraws
        The beam draws.
    lmax : int
        Largest multipole.

    Returns
    -------
    str or None
        The note, None when the Gaussian part reaches B_l^2 = 1e-3 by lmax.
    """
    sp, sm = sky_sigmas(
        np.median(draws.sigma_arcmin),
        np.median(draws.r),
        0.0,
        float(np.mean(draws.x_star)),
        float(np.mean(draws.y_star)),
    )
    need = needed_lmax(float(sp), float(sm))
    if need <= lmax:
        return None
    return (
        f"lmax = {lmax}: the window is written to it, but B_l^2 is still above {BL2_FLOOR:g} "
        f"at lmax (it reaches it at l = {need} for the median beam's Gaussian part)"
    )


def run_provenance(attrs) -> dict:
    """The scenario name, sampler seed and channel label a posterior's attributes give.

    Parameters
    ----------
    attrs : mapping
        The posterior's attributes.

    Returns
    -------
    dict
        ``scenario`` ("" without an embedded scenario), ``sample_seed`` (None where not
        recorded), ``label`` (the scenario name, for the RIMO extension's name).
    """
    try:
        sc = embedded_scenario(attrs, "<posterior scenario>")
    except BeamInferError:
        sc = None
    name = "" if sc is None else str(sc.name)
    seed = attrs.get("seed")
    try:
        seed = None if seed is None else int(seed)
    except (TypeError, ValueError):
        seed = None
    return {"scenario": name, "sample_seed": seed, "label": name or "BEAM"}


def input_truth(attrs, lmax: int, sidelobe_fraction: float | None, side=None) -> tuple:
    """The input (simulated) beam's B_l where the posterior's scenario gives it.

    Parameters
    ----------
    attrs : mapping
        The posterior's attributes (embedded scenario).
    lmax : int
        Largest multipole.
    sidelobe_fraction : float or None
        The f_sl the window assumes (None: main beam only); the truth carries the
        simulated power beyond the beam's pattern (``beam.sidelobe_fraction``, which the
        simulator does not place anywhere): (1 - f) B_l for l >= 1.
    side : SidelobeWindow, optional
        The window's sidelobe treatment (what the note compares the simulation with).

    Returns
    -------
    tuple
        (B_l or None, the line saying where the input beam came from, notes).
    """
    beam, note = input_beam(attrs)
    truth = None
    notes = [f"input beam: {note}"]
    if beam is not None:
        try:
            truth = beam_window(beam, lmax)
        except BeamInferError as exc:
            notes.append(f"input beam's window not computed: {exc}")
        else:
            if sidelobe_fraction is not None:
                f_true = _true_fsl(attrs)
                truth = with_sidelobes(truth, f_true)
                if side is not None and side.f_grid is not None:
                    notes.append(
                        f"the simulation put f = {f_true:g} beyond its beam's pattern; the "
                        f"window takes f_sl = {sidelobe_fraction:.3g}, of it "
                        f"{side.f_grid:.3g} in the model's grid beyond the main beam and "
                        f"{side.f_beyond_grid:.3g} beyond the grid (window 0 for l >= 1)"
                    )
                elif abs(f_true - sidelobe_fraction) > 1e-12:
                    notes.append(
                        f"the simulation used f_sl = {f_true:g}, the window assumes "
                        f"f_sl = {sidelobe_fraction:g}"
                    )
    return truth, note, notes


def centroid(draws) -> tuple[float, float]:
    """Median over draws of the beam centroid (direction cosines)."""
    x, y = draws.x_star, draws.y_star
    if draws.order:
        g1, g2 = shape_coordinates(draws.r, draws.eps_deg)
        d = centroid_offsets(draws.sigma_arcmin, g1, g2, draws.coeffs, draws.order)
        x, y = x + d[:, 0], y + d[:, 1]
    return float(np.median(x)), float(np.median(y))


def _true_fsl(attrs) -> float:
    sc = embedded_scenario(attrs, "<posterior scenario>")
    return float(sc.beam.sidelobe_fraction) if sc is not None else 0.0


@dataclass(frozen=True)
class WindowResult:
    """A window function of posterior draws, its bands and where the input beam falls.

    Attributes
    ----------
    stats : WindowStats
        Bands, fractional error, eigenmodes.
    truth : numpy.ndarray or None
        The input (simulated) beam's B_l, shape (lmax + 1,), where known.
    truth_check : dict
        ``available``, ``checked_up_to_l``, ``outside_68`` ... (:func:`truth_check`) and
        ``source`` (where the input beam came from); an envelope's also ``models``.
    inputs : tuple of dict
        Per posterior file: ``path``, ``sha256``, ``model``, ``n_draws``.
    settings : dict
        window.json's ``settings`` (options, definition, centre, method, sidelobes, bands,
        and the combine step's block: ``stacking`` or ``envelope``).
    n_draws : int
        Draws the bands are taken over.
    notes : list of str
        What a reader must know (input beam, sidelobes, weights).
    simultaneous_rule : str
        How the simultaneous 95 % band was formed.
    provenance : dict
        The first posterior's scenario name, sampler seed and channel label
        (:func:`run_provenance`).
    """

    stats: WindowStats
    truth: np.ndarray | None
    truth_check: dict
    inputs: tuple
    settings: dict
    n_draws: int
    notes: list = field(default_factory=list)
    simultaneous_rule: str = SIMULTANEOUS_RULE
    provenance: dict = field(default_factory=dict)


@dataclass(frozen=True)
class WindowOptions:
    """The checked options every window shares.

    Attributes
    ----------
    lmax : int
        Largest multipole.
    sidelobe_fraction, sidelobe_rel_error : float or None
        f_sl and its 1-sigma relative error (None: main beam only).
    n_modes : int
        Covariance eigenmodes kept.
    seed : int
        Seed of the f_sl draws (and of a mixture's subsets).
    sidelobe_beam : mapping or None
        The beam model f_sl came from (None: far sidelobes).
    """

    lmax: int
    sidelobe_fraction: float | None
    sidelobe_rel_error: float | None
    n_modes: int
    seed: int
    sidelobe_beam: object = None

    def f_sl(self, n: int):
        """f_sl drawn for ``n`` draws (:func:`sidelobe_draws`), None without sidelobes."""
        if self.sidelobe_fraction is None:
            return None
        rel = 0.0 if self.sidelobe_rel_error is None else self.sidelobe_rel_error
        return sidelobe_draws(n, self.sidelobe_fraction, rel, self.seed)


@dataclass(frozen=True)
class Weighting:
    """Models' weights (a stacked window).

    Attributes
    ----------
    names : list of str
        The models, in the posteriors' order.
    weights : numpy.ndarray
        w_k, summing to 1.
    how : str
        Where the weights came from.
    """

    names: list
    weights: np.ndarray
    how: str


@dataclass(frozen=True)
class Combined:
    """What a combine step gives the pipeline.

    Attributes
    ----------
    stats : WindowStats
        The combined window.
    n_draws : int
        Its draws.
    model : str
        ``settings["model"]``.
    centroid : tuple of float
        (x*, y*) recorded.
    centre : str or None
        How the centroid was formed from the models' (None: one model's centroid).
    block : dict
        The step's own ``settings`` entries (``stacking`` or ``envelope``), last.
    notes : list of str
        Its notes, after the input and sidelobe notes.
    per_model : tuple of WindowStats
        Each model's window, where the truth is also checked per model (an envelope).
    simultaneous_rule : str
        How the simultaneous band was formed.
    """

    stats: WindowStats
    n_draws: int
    model: str
    centroid: tuple
    centre: str | None = None
    block: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    per_model: tuple = ()
    simultaneous_rule: str = SIMULTANEOUS_RULE


class CombineStep(Protocol):
    """How a window reads its posteriors and reduces their B_l draws to one window."""

    def check_count(self, paths: list) -> None:
        """Refuse too few (or too many) posteriors, before any other check."""

    def read(self, paths: list) -> list:
        """The posteriors' beam draws (one :class:`WindowDraws` per model)."""

    def weigh(self, paths: list, draws: list) -> Weighting | None:
        """The models' weights, or None where every model enters."""

    def combine(self, paths, draws, weighting, options: WindowOptions, side) -> Combined:
        """Each model's B_l draws reduced to one window."""


@dataclass(frozen=True)
class SingleModel:
    """One beam fit's window: its posterior files pooled, f_sl drawn per draw."""

    def check_count(self, paths: list) -> None:
        """Any number of files (runs of one fit)."""

    def read(self, paths: list) -> list:
        """One pooled :class:`WindowDraws` of all the files."""
        return [read_window_draws(paths)]

    def weigh(self, paths: list, draws: list) -> None:
        """No weights: one model."""
        return None

    def combine(self, paths, draws, weighting, options: WindowOptions, side) -> Combined:
        """The window of the pooled draws."""
        (one,) = draws
        bl = model_windows(one, options, side)
        return Combined(
            stats=window_stats(bl, options.n_modes),
            n_draws=one.n_draws,
            model=one.inputs[0]["model"],
            centroid=centroid(one),
        )


def model_windows(draws: WindowDraws, options: WindowOptions, side) -> np.ndarray:
    """One model's B_l draws, f_sl drawn per draw, as its own window computes them.

    Parameters
    ----------
    draws : WindowDraws
        The model's draws.
    options : WindowOptions
        The window's options.
    side : SidelobeWindow or None
        The sidelobe treatment (:func:`sidelobe_setup`).

    Returns
    -------
    numpy.ndarray
        B_l, shape (n_draws, lmax + 1).
    """
    return draw_windows(
        draws,
        options.lmax,
        options.f_sl(draws.n_draws),
        radius_rad=None if side is None else side.radius_rad,
        bl_sidelobes=None if side is None else side.bl,
    )


def window_settings(draws, combined: Combined, options: WindowOptions, side_settings) -> dict:
    """window.json's ``settings`` of a window (one model's or several models').

    Parameters
    ----------
    draws : sequence of WindowDraws
        The models' draws (their methods are listed).
    combined : Combined
        The combine step's model label, centroid and block.
    options : WindowOptions
        The window's options.
    side_settings : dict
        ``sidelobe_approximation`` and ``sidelobes`` (:func:`sidelobe_setup`).

    Returns
    -------
    dict
        The settings, in the order window.json has always had them.
    """
    f_sl, rel = options.sidelobe_fraction, options.sidelobe_rel_error
    methods = sorted({METHODS["hermite" if d.order else "gaussian"] for d in draws})
    centre = CENTRE if combined.centre is None else f"{CENTRE} ({combined.centre})"
    return {
        "lmax": options.lmax,
        "sidelobe_fraction": f_sl,
        "sidelobe_rel_error": None if f_sl is None else float(rel or 0.0),
        "n_modes": options.n_modes,
        "seed": options.seed,
        "definition": DEFINITION,
        "centre": centre,
        "centroid_x_star": float(combined.centroid[0]),
        "centroid_y_star": float(combined.centroid[1]),
        "model": combined.model,
        "method": "; ".join(methods),
        "projection": PROJECTION,
        **side_settings,
        "bands": {name: [lo, hi] for name, lo, hi in BANDS},
        **combined.block,
    }


def _per_model_truth(truth, combined: Combined, models) -> dict:
    """Per model, how many l of each band miss the truth (an envelope's check)."""
    return {
        str(k): {
            "model": m,
            **{
                f"n_{key}": len(v)
                for key, v in truth_check(truth, s).items()
                if key.startswith("outside_")
            },
        }
        for k, (m, s) in enumerate(zip(models, combined.per_model, strict=True))
    }


def window_pipeline(
    posterior_paths,
    step: CombineStep | None = None,
    *,
    lmax: int,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    n_modes: int = 5,
    seed: int = 0,
    sidelobe_beam=None,
) -> WindowResult:
    """The window of posterior draws, combined by ``step`` (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        The posterior files (one model's, or one per alternative model).
    step : CombineStep, optional
        How the models combine; default :class:`SingleModel`.
    lmax : int
        Largest multipole (>= 2; where the median B_l^2 does not reach 1e-3 by lmax,
        ``notes`` says so and the window is written to lmax all the same).
    sidelobe_fraction : float, optional
        f_sl: the window of main beam plus sidelobes, normalised over 4 pi; None:
        the main beam alone.
    sidelobe_rel_error : float, optional
        1-sigma relative error of f_sl, drawn per posterior draw (default 0).
    n_modes : int
        Covariance eigenmodes kept.
    seed : int
        Seed of the f_sl draws (and of a mixture's subsets).
    sidelobe_beam : mapping, optional
        The beam model f_sl came from (:mod:`beaminfer.products.window.sidelobes`);
        None: far sidelobes, B_l(sidelobes) = 0 for l >= 1.

    Returns
    -------
    WindowResult
        The window, its settings, truth check and notes.

    Raises
    ------
    BeamInferError
        Bad options or an unusable posterior.
    """
    step = SingleModel() if step is None else step
    lmax = check_lmax(lmax)
    paths = [str(p) for p in posterior_paths]
    step.check_count(paths)
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise WindowError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    if sidelobe_fraction is None and sidelobe_rel_error is not None:
        raise WindowError("sidelobe_rel_error needs sidelobe_fraction")
    options = WindowOptions(
        lmax, sidelobe_fraction, sidelobe_rel_error, n_modes, seed, sidelobe_beam
    )
    draws = step.read(paths)
    # the window's arrays, from lmax, the draws and the models: refused before they are made
    check_window_memory(lmax, sum(d.n_draws for d in draws), len(draws))
    weighting = step.weigh(paths, draws)
    live = (
        list(draws)
        if weighting is None
        else [d for d, w in zip(draws, weighting.weights, strict=True) if w > 0]
    )
    short = sorted({n for n in (lmax_note(d, lmax) for d in live) if n is not None})
    side, side_settings, side_notes = sidelobe_setup(
        live, lmax, sidelobe_fraction, sidelobe_rel_error, sidelobe_beam
    )
    combined = step.combine(paths, draws, weighting, options, side)
    truth, source, notes = input_truth(draws[0].attrs, lmax, sidelobe_fraction, side)
    checked = truth_check(truth, combined.stats) | {"source": source}
    if truth is not None and combined.per_model:
        checked["models"] = _per_model_truth(truth, combined, [d.inputs[0]["model"] for d in draws])
    return WindowResult(
        stats=combined.stats,
        truth=truth,
        truth_check=checked,
        inputs=tuple(r for d in draws for r in d.inputs),
        settings=window_settings(draws, combined, options, side_settings),
        n_draws=int(combined.n_draws),
        notes=notes + side_notes + list(combined.notes) + short,
        simultaneous_rule=combined.simultaneous_rule,
        provenance=run_provenance(draws[0].attrs),
    )
