"""The steps of ``beaminfer run`` other than sampling, each one library call.

The sample step is :func:`beaminfer.workflow.sample.sample_products`; the step loop
and its resume decisions are :mod:`beaminfer.workflow.run`.
"""

from __future__ import annotations

from pathlib import Path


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
        The TOD files (all of them or, on an error or interrupt, none).
    """
    from beaminfer.simulate.run import simulate

    return simulate(sc, out_dir, seed=seed, force=True, progress=progress, check=check)


def budget_step(posterior_path, out_dir, options: dict) -> list[Path]:
    """The T_b budget of a posterior (:mod:`beaminfer.science.budget`).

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
    from beaminfer.science.budget import budget_from_posteriors, write_budget

    result = budget_from_posteriors([str(posterior_path)], **options)
    return [Path(p) for p in write_budget(result, out_dir, force=True)]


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
    from beaminfer.formats.posterior import read_posterior
    from beaminfer.formats.products import write_ppc
    from beaminfer.infer.ppc import ppc
    from beaminfer.infer.products import build_model

    model = build_model(
        [str(p) for p in tods],
        settings.model,
        pointing=settings.pointing,
        smearing=settings.smearing,
        scenario=str(scenario_path) if Path(scenario_path).exists() else None,
    )
    idata = read_posterior(posterior_path)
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
