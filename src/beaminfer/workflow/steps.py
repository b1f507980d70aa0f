"""The steps of ``beaminfer run`` other than sampling, each one library call.

The sample step is :func:`beaminfer.workflow.sample.sample_products`; the step loop
and its resume decisions are :mod:`beaminfer.workflow.run`.
"""

from __future__ import annotations

import math
from pathlib import Path

from beaminfer.formats.posterior import read_posterior
from beaminfer.formats.products import write_ppc
from beaminfer.infer.ppc import ppc
from beaminfer.products.budget import budget_from_posteriors, write_budget
from beaminfer.products.combine.envelope import EnvelopeModels
from beaminfer.products.window.compute import needed_lmax, sky_sigmas
from beaminfer.products.window.products import window_products
from beaminfer.workflow.simulation import simulate_products


def simulate_step(sc, out_dir, seed: int, progress: bool, check=None) -> list[Path]:
    """Simulate the scenario's transits into ``out_dir``.

    Parameters
    ----------
    sc : Scenario
        The scenario.
    out_dir : path-like
        The run directory.
    seed : int
        The simulation seed.
    progress : bool
        Show a progress bar.
    check : callable, optional
        The run's interrupt check, called before the TOD files are put in place.

    Returns
    -------
    list of Path
        The TOD files (all of them or, on an error or interrupt, none), then the input
        beam's true window (:func:`beaminfer.workflow.simulation.simulate_products`).
    """
    return simulate_products(sc, out_dir, seed=seed, force=True, progress=progress, check=check)


def budget_step(posterior_path, out_dir, options: dict) -> list[Path]:
    """The T_b budget of a posterior (:mod:`beaminfer.products.budget`).

    Parameters
    ----------
    posterior_path : path-like
        The posterior file.
    out_dir : path-like
        The run directory.
    options : dict
        The scenario's ``[budget]`` table (keyword arguments of ``tb_budget``).

    Returns
    -------
    list of Path
        ``budget.json``, ``budget.csv``, ``budget_shares.png``.
    """
    result = budget_from_posteriors([str(posterior_path)], **options)
    return [Path(p) for p in write_budget(result, out_dir, force=True)]


#: ``beaminfer run`` takes lmax where a Gaussian of the MAP beam has B_l^2 = this level
#: (ten times below the 1e-3 point the window command requires), rounded up.
WINDOW_LMAX_LEVEL = 1e-4
#: ... to a multiple of this.
WINDOW_LMAX_STEP = 100
#: Covariance eigenmodes the run's window keeps.
WINDOW_MODES = 5


def window_lmax(fit: dict) -> int:
    """The window's lmax for a run: where the MAP beam's B_l^2 falls to 1e-4, rounded up.

    The MAP sigma, r and centre (``r`` = 1 for a circular fit) give the beam's sky
    dispersions (:func:`~beaminfer.products.window.compute.sky_sigmas`); the
    multipole where that Gaussian's window reaches :data:`WINDOW_LMAX_LEVEL` is
    rounded up to a multiple of :data:`WINDOW_LMAX_STEP`. For paper Jupiter I
    (sigma = 14.0 arcmin, r = 1.3) that is 800 (B_l^2 = 1e-4 at l = 759).

    Parameters
    ----------
    fit : dict
        The fit product (``params`` with ``sigma_arcmin`` and ``x_star``, ``y_star``,
        and ``r`` for an elliptical fit).

    Returns
    -------
    int
        lmax.
    """
    p = fit["params"]

    def value(name, default):
        v = p.get(name, {}).get("value", default)
        return float(v[0] if isinstance(v, list) else v)

    sp, sm = sky_sigmas(
        value("sigma_arcmin", None),
        value("r", 1.0),
        0.0,
        value("x_star", 0.0),
        value("y_star", 0.0),
    )
    need = needed_lmax(float(sp), float(sm), level=WINDOW_LMAX_LEVEL)
    return int(math.ceil(need / WINDOW_LMAX_STEP) * WINDOW_LMAX_STEP)


def window_params(fit: dict, budget: dict, seed: int) -> dict:
    """The window step's settings: lmax from the fit, f_sl as the budget used it.

    Parameters
    ----------
    fit : dict
        The fit product (:func:`window_lmax`).
    budget : dict
        The budget product (its ``inputs.sidelobe_fraction`` and
        ``inputs.sidelobe_rel_error``, and the beam model its posteriors name,
        ``posteriors[i].beam_model``, read from the TODs' attributes by
        :func:`beaminfer.beams.sidelobe.beam_model_from_tod_attrs`).
    seed : int
        Seed of the f_sl draws.

    Returns
    -------
    dict
        ``lmax``, ``sidelobe_fraction``, ``sidelobe_rel_error``, ``sidelobe_beam``,
        ``n_modes``, ``seed`` (keyword arguments of ``window_products``). ``sidelobe_beam``
        is the beam model every posterior names (None if none or several): the window
        counts the sidelobe power once, with the budget's boundary, where f_sl is that
        model's (:mod:`beaminfer.products.window.sidelobes`; checked there, else far
        sidelobes).
    """
    inputs = budget.get("inputs", {})
    f_sl = inputs.get("sidelobe_fraction")
    rel = inputs.get("sidelobe_rel_error")
    models = [p.get("beam_model") for p in budget.get("posteriors", [])]
    one = models[0] if models and all(m == models[0] for m in models) else None
    return {
        "lmax": window_lmax(fit),
        "sidelobe_fraction": None if f_sl is None else float(f_sl),
        "sidelobe_rel_error": None if f_sl is None or rel is None else float(rel),
        "sidelobe_beam": None if f_sl is None or not one else dict(one),
        "n_modes": WINDOW_MODES,
        "seed": int(seed),
    }


def window_step(posterior_path, out_dir, params: dict, candidates=None) -> list[Path]:
    """The beam window function of the posterior (:mod:`beaminfer.products.window`).

    Parameters
    ----------
    posterior_path : path-like
        The posterior file.
    out_dir : path-like
        The run directory.
    params : dict
        :func:`window_params`.
    candidates : sequence of path-like, optional
        With two or more (``--model auto``: the LOO-equivalent models, every model within
        2 dse of the best elpd_loo), the window is their envelope
        (:class:`~beaminfer.products.combine.envelope.EnvelopeModels`: the union of their
        bands) instead of ``posterior_path``'s alone.

    Returns
    -------
    list of Path
        ``window.fits``, ``window.csv``, ``window.png``, ``window.txt``,
        ``window.json``.
    """
    if candidates is not None and len(candidates) > 1:
        paths, step = [str(p) for p in candidates], EnvelopeModels(label="LOO-equivalent models")
    else:
        paths, step = [str(posterior_path)], None
    return [Path(p) for p in window_products(paths, out_dir, step, force=True, **params)]


def ppc_step(settings, tods, posterior_path, scenario_path, out_path) -> Path:
    """The posterior predictive check of the run's posterior, written as JSON.

    Parameters
    ----------
    settings : RunSettings
        The run's model and seed.
    tods : list of path-like
        The run's TOD files.
    posterior_path : path-like
        The run's posterior.
    scenario_path : path-like
        The run's scenario copy (its priors).
    out_path : path-like
        The PPC JSON.

    Returns
    -------
    Path
        ``out_path``.
    """
    from beaminfer.infer.products import build_model

    idata = read_posterior(posterior_path)  # its noise model is the PPC's
    model = build_model(
        [str(p) for p in tods],
        settings.model,
        pointing=settings.pointing,
        smearing=settings.smearing,
        scenario=str(scenario_path) if Path(scenario_path).exists() else None,
        noise=str(idata.posterior.attrs.get("noise_model", "white")),
    )
    return write_ppc(out_path, ppc(model, idata.posterior, seed=settings.seed), force=True)


def report_step(run_dir, manifest: dict) -> list[Path]:
    """Write the run's report and figures (:func:`beaminfer.report.html.build_report`).

    Parameters
    ----------
    run_dir : path-like
        The run directory.
    manifest : dict
        Its manifest (provenance and the file table).

    Returns
    -------
    list of Path
        The PNG figures and ``report.html``.
    """
    from beaminfer.report.html import build_report

    return build_report(run_dir, manifest=manifest)
