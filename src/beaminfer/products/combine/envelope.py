"""The envelope window of alternative beam models: the union of their bands.

Posteriors p(B_l | d, M_k) of K alternative beam models of one data set (``run --model
auto``: the models within 2 dse of the best PSIS-LOO) each give their window draws as one
posterior does (:func:`~beaminfer.products.window.compute.draw_windows`, f_sl drawn per
draw with the run's seed). The envelope's bands are the union of the models' bands:

    lo_l = min_k lo_l(M_k),    hi_l = max_k hi_l(M_k)

for the 68 % and 95 % central bands and for the simultaneous 95 % band
(:func:`~beaminfer.products.window.compute.simultaneous_band`). The median, sd(B_l^2) (so
``FRAC_ERR_BL2``) and the covariance eigenmodes are those of the equal-weight mixture of
the models' draws: N draws per model, N the most draws of any model, model k's m_k draws
each taken floor(N / m_k) times plus a seeded subset of N mod m_k of them
(:func:`~beaminfer.products.combine.stacking.mixture_indices`), so that the covariance
carries the spread between the models. For one model the envelope is exactly that
model's window. Why the envelope (the window SBC of docs/window.md): it holds the truth
at every l <= 600 on more simulations than the stacked mixture or any one model.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from beaminfer.products.combine.stacking import Alternatives, mixture_indices
from beaminfer.products.window.compute import BANDS, window_stats
from beaminfer.products.window.pipeline import (
    Combined,
    WindowResult,
    centroid,
    model_windows,
    window_pipeline,
)
from beaminfer.products.window.products import window_products

#: What the envelope is (window.json's ``settings.envelope.rule``).
ENVELOPE_RULE = (
    "68/95 % and simultaneous 95 % bands: the lowest lower edge and highest upper edge of "
    "the models' bands at each l; median, sd and eigenmodes: the equal-weight mixture of "
    "the models' draws, the same number per model (docs/window.md)"
)
#: The band edges whose setting model is counted, (band key, lower key, upper key).
EDGES = tuple((n, f"lo{n}", f"hi{n}") for n, _, _ in BANDS) + (
    ("simultaneous_95", "slo95", "shi95"),
)


def envelope_stats(stats_by_model, mixture_stats):
    """The envelope's summary: the models' band edges min/max'd, the mixture's the rest.

    Parameters
    ----------
    stats_by_model : sequence of WindowStats
        Each model's window (one lmax).
    mixture_stats : WindowStats
        The window of the models' equal-weight mixture (its median, ``frac_err_bl2``,
        eigenmodes, ``l_floor``, ``n_draws``).

    Returns
    -------
    WindowStats
        ``bl`` and ``bl2``: ``median`` the mixture's; every lower edge the minimum over
        models, every upper edge the maximum; ``simultaneous_c`` the models' c.
    """
    bands = {}
    for attr in ("bl", "bl2"):
        q = {"median": getattr(mixture_stats, attr)["median"]}
        for key in getattr(stats_by_model[0], attr):
            if key == "median":
                continue
            edges = np.array([getattr(s, attr)[key] for s in stats_by_model])
            q[key] = edges.min(axis=0) if key.startswith(("lo", "slo")) else edges.max(axis=0)
        bands[attr] = q
    return replace(
        mixture_stats,
        bl=bands["bl"],
        bl2=bands["bl2"],
        simultaneous_c=tuple(float(s.simultaneous_c) for s in stats_by_model),
    )


def edge_counts(stats_by_model, l_floor: int) -> list[dict]:
    """Per model, at how many l = 1 ... ``l_floor`` it sets each envelope edge.

    Parameters
    ----------
    stats_by_model : sequence of WindowStats
        The models' windows.
    l_floor : int
        The last l counted (the envelope's, where its median B_l^2 reaches 1e-3).

    Returns
    -------
    list of dict
        Per model: ``lowest_lo68``, ``highest_hi68``, ``lowest_lo95``, ``highest_hi95``,
        ``lowest_slo95``, ``highest_shi95`` (counts of l; a tie goes to the earlier model).
    """
    out = [{} for _ in stats_by_model]
    for _, lo_key, hi_key in EDGES:
        for key, pick, name in ((lo_key, np.argmin, "lowest"), (hi_key, np.argmax, "highest")):
            edges = np.array([s.bl2[key][1 : l_floor + 1] for s in stats_by_model])
            who = np.bincount(pick(edges, axis=0), minlength=len(stats_by_model))
            for rec, n in zip(out, who, strict=True):
                rec[f"{name}_{key}"] = int(n)
    return out


#: How an envelope's simultaneous 95 % band is formed (window.json's ``simultaneous_95``).
ENVELOPE_SIMULTANEOUS_RULE = (
    "the union of the models' simultaneous 95 % bands (each: median_l +- c_k sd_l over "
    "model k's draws, c_k in settings.envelope)"
)


@dataclass(frozen=True)
class EnvelopeModels(Alternatives):
    """The combine step of an envelope window: the union of the models' bands.

    Attributes
    ----------
    label : str
        What the notes call the models ("LOO-equivalent models" for ``run --model auto``).
    """

    least: int = 1
    option: str = "--envelope"
    label: str = "alternative beam models"

    def combine(self, paths: list, draws: list, weighting, options, side) -> Combined:
        """Each model's window as its own, their band edges min/max'd."""
        bls = [model_windows(d, options, side) for d in draws]
        per_model = [window_stats(b, options.n_modes) for b in bls]
        n_each = max(b.shape[0] for b in bls)
        seed = options.seed
        mix = np.concatenate(
            [b[mixture_indices(b.shape[0], n_each, seed, k)] for k, b in enumerate(bls)], axis=0
        )
        stats = envelope_stats(per_model, window_stats(mix, options.n_modes))
        centres = [centroid(d) for d in draws]
        models = [d.inputs[0]["model"] for d in draws]
        counts = edge_counts(per_model, stats.l_floor)
        envelope = {
            "models": models,
            "posteriors": [
                {"path": p, "sha256": d.inputs[0]["sha256"]}
                for p, d in zip(paths, draws, strict=True)
            ],
            "n_draws_per_model": [int(d.n_draws) for d in draws],
            "mixture_draws_per_model": n_each,
            "simultaneous_c": [float(s.simultaneous_c) for s in per_model],
            "centroids": [[float(c[0]), float(c[1])] for c in centres],
            "edges_counted_over": f"l = 1 to {stats.l_floor}",
            "edges": [{"model": m, **c} for m, c in zip(models, counts, strict=True)],
            "rule": ENVELOPE_RULE,
        }
        note = (
            f"envelope of the {self.label}' windows: {', '.join(models)} (68/95 % and "
            "simultaneous 95 % bands: the lowest lower and highest upper edge of the models' "
            f"bands; median, sd and eigenmodes: their equal-weight mixture, {n_each} draws "
            "per model)"
        )
        return Combined(
            stats=stats,
            n_draws=int(mix.shape[0]),
            model="envelope: " + " + ".join(models),
            centroid=tuple(np.mean(np.array(centres), axis=0)),
            centre="per model; the mean of the models' centroids here",
            block={"envelope": envelope},
            notes=[note],
            per_model=tuple(per_model),
            simultaneous_rule=ENVELOPE_SIMULTANEOUS_RULE,
        )


def envelope_window_result(
    posterior_paths, *, what: str = "alternative beam models", **options
) -> WindowResult:
    """The envelope window of alternative models' posteriors (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior file per model (one or more), all of the same TODs.
    what : str
        What the notes call the models ("LOO-equivalent models" for ``run --model auto``).
    **options
        ``lmax`` and the other keywords of
        :func:`~beaminfer.products.window.pipeline.window_pipeline` (each model's window
        exactly as its own); ``seed`` also seeds the mixture's subsets.

    Returns
    -------
    WindowResult
        With ``settings["envelope"]``: models, posteriors (sha256), draws per model, the
        mixture's draws per model, each model's c and where it sets the edges; the truth
        check also per model (``truth_check["models"]``).

    Raises
    ------
    BeamInferError
        No posterior, posteriors of different TODs, a TOD, or as
        :func:`~beaminfer.products.window.pipeline.window_pipeline`.
    """
    return window_pipeline(posterior_paths, EnvelopeModels(label=what), **options)


def envelope_window_products(
    posterior_paths,
    out_dir,
    *,
    force: bool = False,
    what: str = "alternative beam models",
    **options,
) -> list:
    """Compute the envelope window of alternative models and write the window products.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior per model, same TODs.
    out_dir : path-like
        Output folder.
    force : bool
        Overwrite existing outputs (refused before any work otherwise).
    what, **options
        See :func:`envelope_window_result`.

    Returns
    -------
    list of Path
        The files of :data:`~beaminfer.products.window.output.OUTPUT_NAMES`.
    """
    return window_products(
        posterior_paths, out_dir, EnvelopeModels(label=what), force=force, **options
    )
