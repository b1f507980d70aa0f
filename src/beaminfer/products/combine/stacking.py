"""A model-averaged window function: the mixture of alternative beam models' B_l draws.

Posteriors p(B_l | d, M_k) of alternative beam models M_k of one data set d, with
weights w_k >= 0, sum_k w_k = 1 (LOO stacking, :func:`arviz.compare` with
``method="stacking"``: the w maximising sum_i log sum_k w_k p(d_i | d_-i, M_k) over
left-out rings i), give the mixture

    p(B_l | d) = sum_k w_k p(B_l | d, M_k),

whose quantiles are the model-averaged bands. It is sampled by taking
n_k draws of model k's B_l, n_k = floor(w_k N) plus one for the N - sum floor(w_k N)
largest remainders w_k N - floor(w_k N) (ties to the earlier model), so that
sum_k n_k = N; model k's m_k draws are each taken floor(n_k / m_k) times plus a
seeded subset of n_k mod m_k of them without replacement. A model with n_k = m_k
contributes exactly its draws, so weights (1, 0, ...) with N = m_1 give exactly the
first model's window. The concatenated draws then get the bands, eigenmodes and
fractional error of :func:`~beaminfer.products.window.compute.window_stats`.
"""

from __future__ import annotations

import math

import numpy as np

from beaminfer.products.window.compute import (
    BANDS,
    WindowError,
    check_lmax,
    draw_windows,
    sidelobe_draws,
    window_stats,
    with_sidelobes,
)
from beaminfer.products.window.read import read_window_draws

#: How far from 1 the sum of the weights may be (ArviZ's are 1 to rounding).
WEIGHT_SUM_TOL = 1e-6
#: How the weights were obtained when ``beaminfer window --stack`` computes them.
STACKING = (
    "LOO stacking of the posteriors' per-ring log-likelihood (arviz.compare, "
    "method='stacking', PSIS-LOO leaving one ring out)"
)


def check_weights(weights, n_models: int) -> np.ndarray:
    """The stacking weights as floats, refused unless finite, >= 0 and summing to 1.

    Parameters
    ----------
    weights : sequence of float
        One weight per model.
    n_models : int
        Number of models.

    Returns
    -------
    numpy.ndarray
        The weights divided by their sum (a rounding-level change), shape (n_models,).

    Raises
    ------
    WindowError
        Wrong count, a negative or non-finite weight, or a sum off 1 by more than
        :data:`WEIGHT_SUM_TOL`.
    """
    try:
        w = np.asarray([float(x) for x in weights], dtype=np.float64)
    except (TypeError, ValueError):
        raise WindowError(f"stacking weights must be numbers, got {weights!r}") from None
    if w.size != n_models:
        raise WindowError(f"{w.size} stacking weights for {n_models} models")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise WindowError(f"stacking weights must be finite and >= 0, got {w.tolist()}")
    if abs(float(w.sum()) - 1.0) > WEIGHT_SUM_TOL:
        raise WindowError(f"stacking weights must sum to 1, got sum {float(w.sum()):.9g}")
    return w / w.sum()


def mixture_counts(weights, n_total: int) -> np.ndarray:
    """Draws per model of an ``n_total``-draw mixture: largest-remainder rounding of w N.

    Parameters
    ----------
    weights : array_like, shape (k,)
        Weights summing to 1 (:func:`check_weights`).
    n_total : int
        N, the mixture's number of draws.

    Returns
    -------
    numpy.ndarray
        n_k (int), summing to N: floor(w_k N), plus one for the largest remainders.
    """
    w = np.asarray(weights, dtype=np.float64)
    exact = w * n_total
    counts = np.floor(exact).astype(np.int64)
    short = int(n_total - counts.sum())
    order = np.argsort(-(exact - counts), kind="stable")
    counts[order[:short]] += 1
    return counts


def mixture_indices(n_draws: int, count: int, seed: int, k: int) -> np.ndarray:
    """Which of a model's ``n_draws`` draws enter the mixture ``count`` times in all.

    Parameters
    ----------
    n_draws : int
        m_k, the model's draws.
    count : int
        n_k, the draws it contributes.
    seed, k : int
        The seed and the model's position (the subset's generator is seeded by both).

    Returns
    -------
    numpy.ndarray
        Indices: each draw floor(n_k / m_k) times, then a sorted subset of
        n_k mod m_k draws taken without replacement (``arange(m_k)`` when n_k = m_k).
    """
    reps, rest = divmod(int(count), int(n_draws))
    full = np.tile(np.arange(n_draws), reps)
    if rest == 0:
        return full
    rng = np.random.default_rng([int(seed), 31, int(k)])
    return np.concatenate([full, np.sort(rng.choice(n_draws, rest, replace=False))])


def stack_windows(bl_by_model, weights, n_total: int | None = None, seed: int = 0):
    """The mixture's B_l draws from each model's B_l draws and the weights.

    Parameters
    ----------
    bl_by_model : sequence of numpy.ndarray, shape (m_k, lmax + 1)
        Each model's window draws (one lmax).
    weights : sequence of float
        w_k, summing to 1.
    n_total : int, optional
        N; default the most draws of a model with w_k > 0.
    seed : int
        Seed of the subsets (:func:`mixture_indices`).

    Returns
    -------
    tuple
        (B_l draws, shape (N, lmax + 1), in model order; n_k per model).

    Raises
    ------
    WindowError
        Bad weights, windows of different lmax, or N < 2.
    """
    bls = [np.asarray(b, dtype=np.float64) for b in bl_by_model]
    w = check_weights(weights, len(bls))
    if len({b.shape[1] for b in bls}) > 1 or any(b.ndim != 2 for b in bls):
        raise WindowError(f"window draws of different shapes {[b.shape for b in bls]}")
    if n_total is None:
        n_total = max(b.shape[0] for b, wk in zip(bls, w, strict=True) if wk > 0)
    if isinstance(n_total, bool) or not isinstance(n_total, int | np.integer) or n_total < 2:
        raise WindowError(f"n_total must be an integer >= 2, got {n_total!r}")
    counts = mixture_counts(w, int(n_total))
    parts = [
        b[mixture_indices(b.shape[0], c, seed, k)]
        for k, (b, c) in enumerate(zip(bls, counts, strict=True))
        if c > 0
    ]
    return np.concatenate(parts, axis=0), counts


def _same_data(draws, paths, what: str = "--stack") -> None:
    """Refuse posteriors whose recorded TODs differ (not alternative models of one data set)."""
    files = [tuple(np.atleast_1d(d.attrs.get("files", [])).astype(str)) for d in draws]
    known = {f for f in files if f}
    if len(known) > 1:
        listed = "; ".join(f"{p}: {', '.join(f) or '?'}" for p, f in zip(paths, files, strict=True))
        raise WindowError(f"{what} needs posteriors of the same TODs, got {listed}")


def read_alternatives(
    posterior_paths,
    *,
    lmax,
    n_modes,
    sidelobe_fraction,
    sidelobe_rel_error,
    least: int = 2,
    what: str = "--stack",
) -> tuple[int, list[str], list]:
    """Check the options and read one posterior per alternative beam model of one data set.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior file per model.
    lmax, n_modes, sidelobe_fraction, sidelobe_rel_error
        As :func:`~beaminfer.products.window.products.window_result` (checked here).
    least : int
        The fewest posteriors accepted.
    what : str
        The option error messages name.

    Returns
    -------
    tuple
        (lmax as an int, the paths as str, one
        :class:`~beaminfer.products.window.read.WindowDraws` per path).

    Raises
    ------
    BeamInferError
        Too few posteriors, bad options, an unreadable posterior (a TOD, say), or
        posteriors of different TODs.
    """
    lmax = check_lmax(lmax)
    paths = [str(p) for p in posterior_paths]
    if len(paths) < least:
        raise WindowError(
            f"{what} needs at least {'two posteriors' if least == 2 else least} "
            "(alternative beam models)"
        )
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise WindowError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    if sidelobe_fraction is None and sidelobe_rel_error is not None:
        raise WindowError("sidelobe_rel_error needs sidelobe_fraction")
    draws = [read_window_draws([p]) for p in paths]
    _same_data(draws, paths, what)
    return lmax, paths, draws


def alternatives_settings(draws, *, model: str, centre: str, centroid, **common) -> dict:
    """The ``settings`` of a window of several models' draws (stacked or envelope).

    Parameters
    ----------
    draws : sequence of WindowDraws
        The models' draws (their methods are listed).
    model : str
        ``settings["model"]``.
    centre : str
        How the centroid below was formed from the models'.
    centroid : tuple of float
        (x*, y*) recorded.
    **common
        ``lmax``, ``sidelobe_fraction``, ``sidelobe_rel_error``, ``n_modes``, ``seed``,
        then the sidelobe entries and the rule's own block, in that order.

    Returns
    -------
    dict
        The settings, keys in the order of a single posterior's.
    """
    from beaminfer.products.window.products import CENTRE, DEFINITION, METHODS, PROJECTION

    f_sl, rel = common.pop("sidelobe_fraction"), common.pop("sidelobe_rel_error")
    head = {k: common.pop(k) for k in ("lmax", "n_modes", "seed")}
    methods = sorted({METHODS["hermite" if d.order else "gaussian"] for d in draws})
    return {
        "lmax": head["lmax"],
        "sidelobe_fraction": f_sl,
        "sidelobe_rel_error": None if f_sl is None else float(rel or 0.0),
        "n_modes": head["n_modes"],
        "seed": head["seed"],
        "definition": DEFINITION,
        "centre": f"{CENTRE} ({centre})",
        "centroid_x_star": float(centroid[0]),
        "centroid_y_star": float(centroid[1]),
        "model": model,
        "method": "; ".join(methods),
        "projection": PROJECTION,
        **{k: common.pop(k) for k in ("sidelobe_approximation", "sidelobes")},
        "bands": {name: [lo, hi] for name, lo, hi in BANDS},
        **common,
    }


def loo_weights(posterior_paths) -> tuple[list[str], np.ndarray]:
    """LOO stacking weights of posteriors of one data set (:mod:`beaminfer.products.compare`).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        Two or more posteriors with per-ring log-likelihood.

    Returns
    -------
    tuple
        (model names in the given order, their weights).
    """
    from beaminfer.products.compare import compare_posteriors
    from beaminfer.products.compare.read import read_posteriors

    named = read_posteriors(list(posterior_paths))
    table = compare_posteriors([(n, idata) for n, idata, _ in named]).table
    names = [n for n, _, _ in named]
    w = np.asarray([float(table.loc[n, "weight"]) for n in names])
    return names, w / w.sum()


def stacked_window_result(
    posterior_paths,
    weights=None,
    *,
    lmax: int,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    n_modes: int = 5,
    seed: int = 0,
    n_total: int | None = None,
    sidelobe_beam=None,
) -> dict:
    """The model-averaged window of alternative models' posteriors (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior file per model, all of the same TODs.
    weights : sequence of float, optional
        w_k in the order of ``posterior_paths``; None: LOO stacking weights
        (:func:`loo_weights`).
    lmax, sidelobe_fraction, sidelobe_rel_error, n_modes, seed
        As :func:`~beaminfer.products.window.products.window_result`; ``seed`` also
        seeds the mixture's subsets.
    n_total : int, optional
        Mixture draws (:func:`stack_windows`).
    sidelobe_beam : mapping, optional
        As :func:`~beaminfer.products.window.products.window_result`.

    Returns
    -------
    dict
        As :func:`~beaminfer.products.window.products.window_result`, with
        ``settings["stacking"]``: models, weights, draws per model, how weighted.

    Raises
    ------
    BeamInferError
        Fewer than two posteriors, posteriors of different TODs, bad weights, or as
        :func:`~beaminfer.products.window.products.window_result`.
    """
    from beaminfer.products.window.products import (
        _centroid,
        input_truth,
        lmax_note,
        run_provenance,
        sidelobe_setup,
        truth_check,
    )

    lmax, paths, draws = read_alternatives(
        posterior_paths,
        lmax=lmax,
        n_modes=n_modes,
        sidelobe_fraction=sidelobe_fraction,
        sidelobe_rel_error=sidelobe_rel_error,
    )
    if weights is None:
        names, w = loo_weights(paths)
        how = STACKING
    else:
        names, w = [d.inputs[0]["model"] for d in draws], check_weights(weights, len(paths))
        how = "given"
    live = [(d, wk) for d, wk in zip(draws, w, strict=True) if wk > 0]
    short = sorted({n for n in (lmax_note(d, lmax) for d, _ in live) if n is not None})
    side, side_settings, side_notes = sidelobe_setup(
        [d for d, _ in live], lmax, sidelobe_fraction, sidelobe_rel_error, sidelobe_beam
    )
    radius = None if side is None else side.radius_rad
    bls = [
        draw_windows(d, lmax, radius_rad=radius) if wk > 0 else np.zeros((1, lmax + 1))
        for d, wk in zip(draws, w, strict=True)
    ]
    bl, counts = stack_windows(bls, w, n_total, seed)
    if sidelobe_fraction is not None:
        rel = 0.0 if sidelobe_rel_error is None else sidelobe_rel_error
        f_sl = sidelobe_draws(bl.shape[0], sidelobe_fraction, rel, seed)
        bl = with_sidelobes(bl, f_sl, side.bl)
    stats = window_stats(bl, n_modes)
    centres = [
        _centroid(d) if wk > 0 else (math.nan, math.nan) for d, wk in zip(draws, w, strict=True)
    ]
    # the weighted mean of the centroids of the models with w_k > 0
    cx = float(sum(wk * _centroid(d)[0] for d, wk in live))
    cy = float(sum(wk * _centroid(d)[1] for d, wk in live))
    truth, note, notes = input_truth(draws[0].attrs, lmax, sidelobe_fraction, side)
    notes = notes + side_notes + short
    models = [d.inputs[0]["model"] for d in draws]
    stacking = {
        "weights_from": how,
        "models": names,
        "weights": [float(x) for x in w],
        "posteriors": paths,
        "n_draws_per_model": [int(d.n_draws) for d in draws],
        "mixture_draws_per_model": [int(c) for c in counts],
        "centroids": [[float(c[0]), float(c[1])] for c in centres],
        "rule": "mixture sum_k w_k p(B_l | d, M_k), n_k draws of model k (docs/window.md)",
    }
    settings = alternatives_settings(
        draws,
        model="stacked: " + " + ".join(f"{m} {x:.3f}" for m, x in zip(models, w, strict=True)),
        centre="per model; the weighted mean of the models' centroids here",
        centroid=(cx, cy),
        lmax=lmax,
        sidelobe_fraction=sidelobe_fraction,
        sidelobe_rel_error=sidelobe_rel_error,
        n_modes=n_modes,
        seed=seed,
        **side_settings,
        stacking=stacking,
    )
    listed = ", ".join(f"{n} {x:.3f}" for n, x in zip(names, w, strict=True))
    lead = "model-averaged by LOO stacking: weights " if how == STACKING else "given weights: "
    notes.append(f"{lead}{listed}")
    return {
        "stats": stats,
        "truth": truth,
        "truth_check": truth_check(truth, stats) | {"source": note},
        "inputs": tuple(r for d in draws for r in d.inputs),
        "settings": settings,
        "n_draws": int(bl.shape[0]),
        "notes": notes,
        "provenance": run_provenance(draws[0].attrs),
    }


def stacked_window_products(
    posterior_paths, out_dir, weights=None, *, force: bool = False, **options
) -> list:
    """Compute the model-averaged window and write the window products.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior per model, same TODs.
    out_dir : path-like
        Output folder.
    weights : sequence of float, optional
        See :func:`stacked_window_result`.
    force : bool
        Overwrite existing outputs (refused before any work otherwise).
    **options
        ``lmax`` and the rest of :func:`stacked_window_result`'s keywords.

    Returns
    -------
    list of Path
        The files of :data:`~beaminfer.products.window.output.OUTPUT_NAMES`.

    Raises
    ------
    BeamInferError
        As :func:`stacked_window_result`, an existing output without ``force``, or
        ``out_dir`` not a folder; nothing is written then.
    """
    from beaminfer.products.window.output import check_out, write_window

    out = check_out(out_dir, force)
    result = stacked_window_result(posterior_paths, weights, **options)
    return write_window(result, out, force=force)
