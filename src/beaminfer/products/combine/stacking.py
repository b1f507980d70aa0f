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
from dataclasses import dataclass

import numpy as np

from beaminfer.products.compare import compare_posteriors
from beaminfer.products.compare.read import read_posteriors
from beaminfer.products.window.compute import (
    WindowError,
    draw_windows,
    window_stats,
    with_sidelobes,
)
from beaminfer.products.window.pipeline import (
    Combined,
    Weighting,
    WindowResult,
    centroid,
    window_pipeline,
)
from beaminfer.products.window.products import window_products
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


def _same_data(draws, paths, option: str = "--stack") -> None:
    """Refuse posteriors whose recorded TODs differ (not alternative models of one data set)."""
    files = [tuple(np.atleast_1d(d.attrs.get("files", [])).astype(str)) for d in draws]
    known = {f for f in files if f}
    if len(known) > 1:
        listed = "; ".join(f"{p}: {', '.join(f) or '?'}" for p, f in zip(paths, files, strict=True))
        raise WindowError(f"{option} needs posteriors of the same TODs, got {listed}")


@dataclass(frozen=True)
class Alternatives:
    """Reading alternative beam models of one data set: one posterior per model.

    Attributes
    ----------
    least : int
        The fewest posteriors accepted.
    option : str
        The option error messages name.
    """

    least: int = 2
    option: str = "--stack"

    def check_count(self, paths: list) -> None:
        """Refuse fewer than :attr:`least` posteriors.

        Raises
        ------
        WindowError
            Too few posteriors.
        """
        if len(paths) < self.least:
            raise WindowError(
                f"{self.option} needs at least "
                f"{'two posteriors' if self.least == 2 else self.least} "
                "(alternative beam models)"
            )

    def read(self, paths: list) -> list:
        """One :class:`~beaminfer.products.window.read.WindowDraws` per posterior.

        Raises
        ------
        BeamInferError
            An unreadable posterior (a TOD, say), or posteriors of different TODs.
        """
        draws = [read_window_draws([p]) for p in paths]
        _same_data(draws, paths, self.option)
        return draws

    def weigh(self, paths: list, draws: list) -> Weighting | None:
        """Every model enters (no weights)."""
        return None


@dataclass(frozen=True)
class StackedModels(Alternatives):
    """The combine step of a model-averaged window: the weighted mixture of B_l draws.

    Attributes
    ----------
    weights : sequence of float or None
        w_k in the posteriors' order; None: LOO stacking weights (:func:`loo_weights`).
    n_total : int or None
        Mixture draws (:func:`stack_windows`).
    """

    weights: tuple | None = None
    n_total: int | None = None

    def weigh(self, paths: list, draws: list) -> Weighting:
        """The given weights (checked), or the LOO stacking weights of the posteriors."""
        if self.weights is None:
            names, w = loo_weights(paths)
            return Weighting(names, w, STACKING)
        w = check_weights(self.weights, len(paths))
        return Weighting([d.inputs[0]["model"] for d in draws], w, "given")

    def combine(self, paths: list, draws: list, weighting: Weighting, options, side) -> Combined:
        """The mixture's window; f_sl drawn per mixture draw."""
        w, lmax = weighting.weights, options.lmax
        radius = None if side is None else side.radius_rad
        bls = [
            draw_windows(d, lmax, radius_rad=radius) if wk > 0 else np.zeros((1, lmax + 1))
            for d, wk in zip(draws, w, strict=True)
        ]
        bl, counts = stack_windows(bls, w, self.n_total, options.seed)
        f_sl = options.f_sl(bl.shape[0])
        if f_sl is not None:
            bl = with_sidelobes(bl, f_sl, side.bl)
        live = [(d, wk) for d, wk in zip(draws, w, strict=True) if wk > 0]
        centres = [
            centroid(d) if wk > 0 else (math.nan, math.nan) for d, wk in zip(draws, w, strict=True)
        ]
        # the weighted mean of the centroids of the models with w_k > 0
        cx = float(sum(wk * centroid(d)[0] for d, wk in live))
        cy = float(sum(wk * centroid(d)[1] for d, wk in live))
        models = [d.inputs[0]["model"] for d in draws]
        names, how = weighting.names, weighting.how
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
        listed = ", ".join(f"{n} {x:.3f}" for n, x in zip(names, w, strict=True))
        lead = "model-averaged by LOO stacking: weights " if how == STACKING else "given weights: "
        return Combined(
            stats=window_stats(bl, options.n_modes),
            n_draws=int(bl.shape[0]),
            model="stacked: " + " + ".join(f"{m} {x:.3f}" for m, x in zip(models, w, strict=True)),
            centroid=(cx, cy),
            centre="per model; the weighted mean of the models' centroids here",
            block={"stacking": stacking},
            notes=[f"{lead}{listed}"],
        )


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
    named = read_posteriors(list(posterior_paths))
    table = compare_posteriors([(n, idata) for n, idata, _ in named]).table
    names = [n for n, _, _ in named]
    w = np.asarray([float(table.loc[n, "weight"]) for n in names])
    return names, w / w.sum()


def stacked_window_result(
    posterior_paths, weights=None, *, n_total: int | None = None, **options
) -> WindowResult:
    """The model-averaged window of alternative models' posteriors (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior file per model, all of the same TODs.
    weights : sequence of float, optional
        w_k in the order of ``posterior_paths``; None: LOO stacking weights
        (:func:`loo_weights`).
    n_total : int, optional
        Mixture draws (:func:`stack_windows`).
    **options
        ``lmax`` and the other keywords of
        :func:`~beaminfer.products.window.pipeline.window_pipeline`; ``seed`` also
        seeds the mixture's subsets.

    Returns
    -------
    WindowResult
        With ``settings["stacking"]``: models, weights, draws per model, how weighted.

    Raises
    ------
    BeamInferError
        Fewer than two posteriors, posteriors of different TODs, bad weights, or as
        :func:`~beaminfer.products.window.pipeline.window_pipeline`.
    """
    step = StackedModels(weights=None if weights is None else tuple(weights), n_total=n_total)
    return window_pipeline(posterior_paths, step, **options)


def stacked_window_products(
    posterior_paths, out_dir, weights=None, *, force: bool = False, n_total=None, **options
) -> list:
    """Compute the model-averaged window and write the window products.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior per model, same TODs.
    out_dir : path-like
        Output folder.
    weights, n_total
        See :func:`stacked_window_result`.
    force : bool
        Overwrite existing outputs (refused before any work otherwise).
    **options
        ``lmax`` and the rest of :func:`stacked_window_result`'s keywords.

    Returns
    -------
    list of Path
        The files of :data:`~beaminfer.products.window.output.OUTPUT_NAMES`.
    """
    step = StackedModels(weights=None if weights is None else tuple(weights), n_total=n_total)
    return window_products(posterior_paths, out_dir, step, force=force, **options)
