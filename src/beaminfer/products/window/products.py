"""The window products of some posterior files: read, compute, write (``beaminfer window``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.products.window.compute import (
    BANDS,
    BL2_FLOOR,
    WindowError,
    beam_window,
    check_lmax,
    draw_windows,
    needed_lmax,
    sidelobe_draws,
    sky_sigmas,
    window_stats,
    with_sidelobes,
)
from beaminfer.products.window.output import check_out, write_window
from beaminfer.products.window.read import input_beam, read_window_draws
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


def window_result(
    posterior_paths,
    *,
    lmax: int,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    n_modes: int = 5,
    seed: int = 0,
    sidelobe_beam=None,
) -> dict:
    """The window function of posterior draws, its bands and eigenmodes (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        Posterior files of one beam fit (pooled: see
        :func:`~beaminfer.products.window.read.read_window_draws`).
    lmax : int
        Largest multipole (>= 2; where the median B_l^2 does not reach 1e-3 by lmax,
        ``notes`` says so).
    sidelobe_fraction : float, optional
        f_sl: the window of main beam plus sidelobes, normalised over 4 pi; None:
        the main beam alone.
    sidelobe_rel_error : float, optional
        1-sigma relative error of f_sl, drawn per posterior draw (default 0).
    n_modes : int
        Covariance eigenmodes kept.
    seed : int
        Seed of the f_sl draws.
    sidelobe_beam : mapping, optional
        The beam model f_sl came from (``path``, ``model``, ``x_star``, ``y_star``,
        ``beyond``: :func:`beaminfer.beams.sidelobe.beam_model_from_tod_attrs`):
        the main beam is truncated at the budget's boundary and B_l(sidelobes) is the
        window of the model's power beyond it (:mod:`beaminfer.products.window.sidelobes`).
        None: far sidelobes, B_l(sidelobes) = 0 for l >= 1.

    Returns
    -------
    dict
        ``stats`` (:class:`~beaminfer.products.window.compute.WindowStats`), ``truth``
        (the input beam's B_l or None), ``truth_check``, ``inputs``, ``settings``,
        ``n_draws``, ``notes``.

    Raises
    ------
    BeamInferError
        Bad options or an unusable posterior.
    """
    lmax = check_lmax(lmax)
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise WindowError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    if sidelobe_fraction is None and sidelobe_rel_error is not None:
        raise WindowError("sidelobe_rel_error needs sidelobe_fraction")
    draws = read_window_draws(posterior_paths)
    f_sl = None
    if sidelobe_fraction is not None:
        rel = 0.0 if sidelobe_rel_error is None else sidelobe_rel_error
        f_sl = sidelobe_draws(draws.n_draws, sidelobe_fraction, rel, seed)
    short = lmax_note(draws, lmax)
    side, side_settings, side_notes = sidelobe_setup(
        [draws], lmax, sidelobe_fraction, sidelobe_rel_error, sidelobe_beam
    )
    bl = draw_windows(
        draws,
        lmax,
        f_sl,
        radius_rad=None if side is None else side.radius_rad,
        bl_sidelobes=None if side is None else side.bl,
    )
    stats = window_stats(bl, n_modes)
    centre = _centroid(draws)
    truth, note, notes = input_truth(draws.attrs, lmax, sidelobe_fraction, side)
    notes = notes + side_notes + ([] if short is None else [short])
    settings = {
        "lmax": lmax,
        "sidelobe_fraction": sidelobe_fraction,
        "sidelobe_rel_error": (
            None if sidelobe_fraction is None else float(sidelobe_rel_error or 0.0)
        ),
        "n_modes": n_modes,
        "seed": seed,
        "definition": DEFINITION,
        "centre": CENTRE,
        "centroid_x_star": centre[0],
        "centroid_y_star": centre[1],
        "model": draws.inputs[0]["model"],
        "method": METHODS["hermite" if draws.order else "gaussian"],
        "projection": PROJECTION,
        **side_settings,
        "bands": {name: [lo, hi] for name, lo, hi in BANDS},
    }
    return {
        "stats": stats,
        "truth": truth,
        "truth_check": truth_check(truth, stats) | {"source": note},
        "inputs": draws.inputs,
        "settings": settings,
        "n_draws": draws.n_draws,
        "notes": notes,
        "provenance": run_provenance(draws.attrs),
    }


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
    from beaminfer.infer.products import embedded_scenario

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


def _centroid(draws) -> tuple[float, float]:
    """Median over draws of the beam centroid (direction cosines)."""
    x, y = draws.x_star, draws.y_star
    if draws.order:
        from beaminfer.products.window.compute import shape_coordinates
        from beaminfer.products.window.hermite import centroid_offsets

        g1, g2 = shape_coordinates(draws.r, draws.eps_deg)
        d = centroid_offsets(draws.sigma_arcmin, g1, g2, draws.coeffs, draws.order)
        x, y = x + d[:, 0], y + d[:, 1]
    return float(np.median(x)), float(np.median(y))


def _true_fsl(attrs) -> float:
    from beaminfer.infer.products import embedded_scenario

    sc = embedded_scenario(attrs, "<posterior scenario>")
    return float(sc.beam.sidelobe_fraction) if sc is not None else 0.0


def window_products(
    posterior_paths,
    out_dir,
    *,
    lmax: int,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    force: bool = False,
    n_modes: int = 5,
    seed: int = 0,
    sidelobe_beam=None,
) -> list[Path]:
    """Compute the window function of posterior draws and write its products.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        Posterior files of one beam fit.
    out_dir : path-like
        Output folder (made if missing).
    lmax, sidelobe_fraction, sidelobe_rel_error, n_modes, seed, sidelobe_beam
        See :func:`window_result`.
    force : bool
        Overwrite existing outputs (refused before any work otherwise).

    Returns
    -------
    list of Path
        ``window.fits``, ``window.csv``, ``window.png``, ``window.txt``,
        ``window.json``.

    Raises
    ------
    BeamInferError
        As :func:`window_result`; an existing output without ``force``; ``out_dir``
        not a folder. Nothing is written then.
    """
    out = check_out(out_dir, force)
    result = window_result(
        posterior_paths,
        lmax=lmax,
        sidelobe_fraction=sidelobe_fraction,
        sidelobe_rel_error=sidelobe_rel_error,
        n_modes=n_modes,
        seed=seed,
        sidelobe_beam=sidelobe_beam,
    )
    return write_window(result, out, force=force)
