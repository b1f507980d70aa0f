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

from dataclasses import replace

import numpy as np

from beaminfer.products.combine.stacking import alternatives_settings, mixture_indices
from beaminfer.products.window.compute import (
    BANDS,
    draw_windows,
    sidelobe_draws,
    window_stats,
)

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


def envelope_window_result(
    posterior_paths,
    *,
    lmax: int,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    n_modes: int = 5,
    seed: int = 0,
    sidelobe_beam=None,
    what: str = "alternative beam models",
) -> dict:
    """The envelope window of alternative models' posteriors (nothing written).

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior file per model (one or more), all of the same TODs.
    lmax, sidelobe_fraction, sidelobe_rel_error, n_modes, seed, sidelobe_beam
        As :func:`~beaminfer.products.window.products.window_result` (each model's
        window exactly as its own); ``seed`` also seeds the mixture's subsets.
    what : str
        What the notes call the models ("LOO-equivalent models" for ``run --model auto``).

    Returns
    -------
    dict
        As :func:`~beaminfer.products.window.products.window_result`, with
        ``settings["envelope"]``: models, posteriors (sha256), draws per model, the
        mixture's draws per model, each model's c and where it sets the edges; the
        truth check also per model (``truth_check["models"]``).

    Raises
    ------
    BeamInferError
        No posterior, posteriors of different TODs, a TOD, or as
        :func:`~beaminfer.products.window.products.window_result`.
    """
    from beaminfer.products.combine.stacking import read_alternatives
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
        least=1,
        what="--envelope",
    )
    short = sorted({n for n in (lmax_note(d, lmax) for d in draws) if n is not None})
    side, side_settings, side_notes = sidelobe_setup(
        draws, lmax, sidelobe_fraction, sidelobe_rel_error, sidelobe_beam
    )
    bls = []
    for d in draws:  # each model's window as window_result computes it
        f_sl = None
        if sidelobe_fraction is not None:
            rel = 0.0 if sidelobe_rel_error is None else sidelobe_rel_error
            f_sl = sidelobe_draws(d.n_draws, sidelobe_fraction, rel, seed)
        bls.append(
            draw_windows(
                d,
                lmax,
                f_sl,
                radius_rad=None if side is None else side.radius_rad,
                bl_sidelobes=None if side is None else side.bl,
            )
        )
    per_model = [window_stats(b, n_modes) for b in bls]
    n_each = max(b.shape[0] for b in bls)
    mix = np.concatenate(
        [b[mixture_indices(b.shape[0], n_each, seed, k)] for k, b in enumerate(bls)], axis=0
    )
    stats = envelope_stats(per_model, window_stats(mix, n_modes))
    centres = [_centroid(d) for d in draws]
    truth, note, notes = input_truth(draws[0].attrs, lmax, sidelobe_fraction, side)
    notes = notes + side_notes + short
    models = [d.inputs[0]["model"] for d in draws]
    counts = edge_counts(per_model, stats.l_floor)
    envelope = {
        "models": models,
        "posteriors": [
            {"path": p, "sha256": d.inputs[0]["sha256"]} for p, d in zip(paths, draws, strict=True)
        ],
        "n_draws_per_model": [int(d.n_draws) for d in draws],
        "mixture_draws_per_model": n_each,
        "simultaneous_c": [float(s.simultaneous_c) for s in per_model],
        "centroids": [[float(c[0]), float(c[1])] for c in centres],
        "edges_counted_over": f"l = 1 to {stats.l_floor}",
        "edges": [{"model": m, **c} for m, c in zip(models, counts, strict=True)],
        "rule": ENVELOPE_RULE,
    }
    settings = alternatives_settings(
        draws,
        model="envelope: " + " + ".join(models),
        centre="per model; the mean of the models' centroids here",
        centroid=tuple(np.mean(np.array(centres), axis=0)),
        lmax=lmax,
        sidelobe_fraction=sidelobe_fraction,
        sidelobe_rel_error=sidelobe_rel_error,
        n_modes=n_modes,
        seed=seed,
        **side_settings,
        envelope=envelope,
    )
    notes.append(
        f"envelope of the {what}' windows: {', '.join(models)} (68/95 % and simultaneous "
        "95 % bands: the lowest lower and highest upper edge of the models' bands; median, "
        f"sd and eigenmodes: their equal-weight mixture, {n_each} draws per model)"
    )
    check = truth_check(truth, stats) | {"source": note}
    if truth is not None:
        check["models"] = {
            str(k): {
                "model": m,
                **{
                    f"n_{key}": len(v)
                    for key, v in truth_check(truth, s).items()
                    if key.startswith("outside_")
                },
            }
            for k, (m, s) in enumerate(zip(models, per_model, strict=True))
        }
    return {
        "stats": stats,
        "truth": truth,
        "truth_check": check,
        "inputs": tuple(r for d in draws for r in d.inputs),
        "settings": settings,
        "n_draws": int(mix.shape[0]),
        "notes": notes,
        "provenance": run_provenance(draws[0].attrs),
        "simultaneous_rule": "the union of the models' simultaneous 95 % bands (each: "
        "median_l +- c_k sd_l over model k's draws, c_k in settings.envelope)",
    }


def envelope_window_products(
    posterior_paths,
    out_dir,
    *,
    lmax: int,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    sidelobe_beam=None,
    n_modes: int = 5,
    seed: int = 0,
    force: bool = False,
    what: str = "alternative beam models",
) -> list:
    """Compute the envelope window of alternative models and write the window products.

    Parameters
    ----------
    posterior_paths : sequence of path-like
        One posterior per model, same TODs.
    out_dir : path-like
        Output folder.
    lmax, sidelobe_fraction, sidelobe_rel_error, sidelobe_beam, n_modes, seed, what
        See :func:`envelope_window_result`.
    force : bool
        Overwrite existing outputs (refused before any work otherwise).

    Returns
    -------
    list of Path
        The files of :data:`~beaminfer.products.window.output.OUTPUT_NAMES`.

    Raises
    ------
    BeamInferError
        As :func:`envelope_window_result`, an existing output without ``force``, or
        ``out_dir`` not a folder; nothing is written then.
    """
    from beaminfer.products.window.output import check_out, write_window

    out = check_out(out_dir, force)
    result = envelope_window_result(
        posterior_paths,
        lmax=lmax,
        sidelobe_fraction=sidelobe_fraction,
        sidelobe_rel_error=sidelobe_rel_error,
        n_modes=n_modes,
        seed=seed,
        sidelobe_beam=sidelobe_beam,
        what=what,
    )
    return write_window(result, out, force=force)
