"""The fit and sample steps: MAP fit, NUTS posterior, summary, Fisher bounds, MAP model.

Errors name the settings as this library does (``chains``, ``draws``); the
command line maps them to its flags.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from pathlib import Path

from beaminfer.constants import ESS_MIN, NUTS_CHAINS, NUTS_DRAWS, NUTS_WARMUP, R_HAT_MAX
from beaminfer.errors import BeamInferError
from beaminfer.formats.diagnostics import converged
from beaminfer.formats.files import atomic_group, refuse_existing, sha256_file
from beaminfer.formats.posterior import write_posterior
from beaminfer.formats.products import (
    fit_path,
    product_stem,
    sample_paths,
    write_fisher,
    write_fit,
    write_map_model,
    write_summary,
)
from beaminfer.formats.provenance import inputs_record
from beaminfer.formats.tod import load_transits, read_tod
from beaminfer.products.noise import estimate_dataset, noise_path, read_noise
from beaminfer.workflow.rundir import products_state, write_product_record
from beaminfer.workflow.settings import require_at_least


def noise_estimates(tods, files=None) -> list | None:
    """Each TOD's ``beaminfer noise`` estimate: ``files``, else ``noise_<stem>.json`` beside it.

    Parameters
    ----------
    tods : sequence of path-like
        The TOD files.
    files : sequence of path-like or None
        Estimate files, one per TOD (in order); None looks beside each TOD
        (:func:`~beaminfer.products.noise.noise_path`) and takes the TOD's attributes
        where there is none.

    Returns
    -------
    list or None
        Per TOD None or ``(path, estimate dict)``; None when no TOD has one.

    Raises
    ------
    BeamInferError
        A file is not a noise estimate, their number is not the TODs', or an estimate
        was made of another TOD (its recorded SHA-256 differs).
    """
    if files and len(files) != len(tods):
        raise BeamInferError(f"{len(files)} --noise-estimate files for {len(tods)} TOD files")
    out = []
    for k, tod in enumerate(tods):
        path = Path(files[k]) if files else noise_path(tod)
        if not files and not path.is_file():
            out.append(None)
            continue
        doc = read_noise(path)
        made_of = {i.get("sha256") for i in doc.get("inputs", [])}
        if sha256_file(tod) not in made_of:
            raise BeamInferError(f"{path}: a noise estimate of another TOD than {tod}")
        out.append((str(path), doc))
    return out if any(e is not None for e in out) else None


def correlated_estimates(tods, estimates, noise, scenario=None) -> list | None:
    """``--noise correlated`` never runs white in disguise: estimate the noise where needed.

    A TOD with no ``beaminfer noise`` estimate whose attributes record no 1/f noise
    (no ``f_knee_hz``, or 0: imported data, a white simulation) gets its estimate made
    here (:func:`beaminfer.products.noise.estimate_dataset`, in memory), and a line on
    stderr says so; where none can be made the error says how to make one. With
    ``--noise auto`` (or none) nothing is estimated: a TOD with no estimate that records
    no ``f_knee_hz`` at all (imported data) is fitted white, and one line on stderr says
    so and how to make an estimate.

    Parameters
    ----------
    tods : sequence of path-like
        The TOD files.
    estimates : list or None
        :func:`noise_estimates`' answer.
    noise : str or None
        The ``--noise`` choice; only ``"correlated"`` makes estimates.
    scenario : str, optional
        The priors' scenario (their median beam sigma sets the off-beam radius of a TOD
        that names no true beam).

    Returns
    -------
    list or None
        ``estimates`` with the made ones filled in (``(source, estimate dict)``).

    Raises
    ------
    BeamInferError
        No estimate can be made (the message names ``beaminfer noise`` and its options).
    """
    from beaminfer.infer.products import priors_for

    if noise in (None, "auto"):
        _say_auto_white(tods, estimates)
    if noise != "correlated":
        return estimates
    out = list(estimates) if estimates else [None] * len(tods)
    for k, tod in enumerate(tods):
        if out[k] is not None:
            continue
        ds = read_tod(tod)
        f_knee = float(ds.attrs.get("f_knee_hz", 0.0) or 0.0)
        if math.isfinite(f_knee) and f_knee > 0:
            continue
        try:
            prior_sigma = priors_for(load_transits([ds]), scenario).sigma_median_arcmin
            data, est = estimate_dataset(ds, prior_sigma_arcmin=prior_sigma)
        except BeamInferError as exc:
            raise BeamInferError(
                f"--noise correlated: {tod} records no 1/f noise (f_knee_hz) and has no noise "
                f"estimate, and none could be made here ({exc}). Make one with `beaminfer "
                f"noise {tod} --radius-arcmin R` (R: a radius outside the beam), or fit with "
                "--noise white"
            ) from exc
        print(
            f"beaminfer: --noise correlated: {tod} has no noise estimate and records no 1/f "
            f"noise: estimated it now ({est.method}): sigma {est.sigma_mk:.4g} mK, f_knee "
            f"{est.f_knee_hz:.4g} +- {est.f_knee_err_hz:.2g} Hz, slope {est.slope:.3g}; "
            f"`beaminfer noise {tod}` saves it",
            file=sys.stderr,
        )
        doc = {"estimate": dataclasses.asdict(est), "selection": data.selection()}
        out[k] = (f"estimated now ({est.method})", doc)
    return out


def _say_auto_white(tods, estimates) -> None:
    """``--noise auto``: one stderr line per TOD fitted white for want of a noise estimate."""
    import xarray as xr

    for k, tod in enumerate(tods):
        if estimates and estimates[k] is not None:
            continue
        try:  # the attributes only (the fit reads and checks the whole TOD)
            with xr.open_dataset(tod, engine="h5netcdf") as ds:
                f_knee = ds.attrs.get("f_knee_hz")
        except (OSError, ValueError):
            continue  # the fit's own read names the problem
        if f_knee is not None and math.isfinite(float(f_knee)):
            continue  # the TOD says what its noise is (0: white)
        print(
            f"beaminfer: --noise auto: {tod} has no noise estimate and records no f_knee_hz: "
            f"fitting white noise; `beaminfer noise {tod}` makes an estimate (--noise auto "
            "then uses it: correlated where its f_knee > 0), or --noise correlated makes one now",
            file=sys.stderr,
        )


def fit_products(
    tods,
    kind: str,
    out_dir,
    *,
    pointing: bool = False,
    smearing: bool = False,
    scenario: str | None = None,
    force: bool = False,
    noise: str | None = None,
    noise_estimate=None,
    noise_offset_sd_mk: float = 0.0,
) -> Path:
    """MAP fit of TOD files with Hessian errors; prints its table and writes its JSON.

    Parameters
    ----------
    tods : sequence of path-like
        The transits (several: a joint fit sharing the beam).
    kind : {"elliptical", "circular"}
        The beam model.
    pointing, smearing : bool
        Model per-ring pointing offsets, rotation smearing.
    scenario : str or None
        Take the ``[priors]`` of this scenario (default: the TOD's own).
    force : bool
        Overwrite an existing output.
    noise, noise_estimate, noise_offset_sd_mk
        The noise model (None: correlated where f_knee > 0), its estimate files
        (:func:`noise_estimates`) and the marginalised per-ring offset's sd (mK).

    Returns
    -------
    Path
        The fit JSON, ``fit_<stem>.json`` in ``out_dir``.
    """
    from beaminfer.infer.fit import fit_map, format_table, truth_from_attrs
    from beaminfer.infer.products import build_model, enable_compile_cache

    path = fit_path(out_dir, product_stem(kind, pointing, smearing))
    refuse_existing([path], force)
    enable_compile_cache()
    model = build_model(
        tods,
        kind,
        pointing=pointing,
        smearing=smearing,
        scenario=scenario,
        noise=noise,
        noise_estimates=correlated_estimates(
            tods, noise_estimates(tods, noise_estimate), noise, scenario
        ),
        noise_offset_sd_mk=noise_offset_sd_mk,
    )
    result = fit_map(model)
    table = format_table(result, truth_from_attrs(model))
    print(table)
    return write_fit(path, result, inputs_record(model.transits), table, force=force)


def sample_products(
    tods,
    kind: str,
    out_dir,
    *,
    stem: str | None = None,
    pointing: bool = False,
    smearing: bool = False,
    scenario: str | None = None,
    chains: int = NUTS_CHAINS,
    draws: int = NUTS_DRAWS,
    warmup: int = NUTS_WARMUP,
    seed: int = 0,
    progress: bool = True,
    force: bool = False,
    verbose: bool = True,
    noise: str | None = None,
    noise_estimate=None,
    noise_offset_sd_mk: float = 0.0,
) -> dict[str, Path]:
    """MAP fit, NUTS posterior, ArviZ summary, Fisher bounds and MAP model of TOD files.

    Parameters
    ----------
    tods : sequence of path-like
        The transits.
    kind : {"elliptical", "circular"}
        The beam model.
    out_dir : path-like
        Output folder.
    stem : str or None
        Name stem of the products; default :func:`~beaminfer.formats.products.product_stem`.
    pointing, smearing : bool
        Model per-ring pointing offsets, rotation smearing.
    scenario : str or None
        Take the ``[priors]`` of this scenario (default: the TOD's own).
    chains, draws, warmup, seed : int
        NUTS settings.
    progress : bool
        Show the sampler's progress bar.
    force : bool
        Overwrite existing outputs.
    verbose : bool
        Print the fit table, the summary and the diagnostics.
    noise, noise_estimate, noise_offset_sd_mk
        As :func:`fit_products`.

    Returns
    -------
    dict of Path
        The files written, keyed as :func:`~beaminfer.formats.products.sample_paths`.

    Raises
    ------
    SettingError
        A NUTS setting is out of range (it names ``chains``, ``draws``, ``warmup`` or
        ``seed``).
    """
    from beaminfer.infer.fisher import fisher_bounds
    from beaminfer.infer.fit import fit_map, format_table, truth_from_attrs
    from beaminfer.infer.products import build_model, enable_compile_cache
    from beaminfer.infer.sample import run_nuts, summarize, to_inference_data

    require_at_least(chains=(chains, 1), draws=(draws, 10), warmup=(warmup, 10), seed=(seed, 0))
    stem = stem or product_stem(kind, pointing, smearing)
    paths = sample_paths(out_dir, stem)
    identity = _sample_identity(
        tods,
        kind=kind,
        pointing=pointing,
        smearing=smearing,
        scenario=scenario,
        chains=chains,
        draws=draws,
        warmup=warmup,
        seed=seed,
        noise=noise,
        noise_estimate=noise_estimate,
        noise_offset_sd_mk=noise_offset_sd_mk,
    )
    state = products_state(out_dir, "sample", stem, identity, paths.values())
    if state == "up to date" and not force:
        names = ", ".join(p.name for p in paths.values())
        print(f"resuming: sample {stem} is up to date ({names}), skipped")
        return paths
    if state == "killed":
        print(f"sample {stem}: redoing the products of a sample run that was killed")
    refuse_existing(paths.values(), force or state == "killed")
    program_cache = enable_compile_cache()
    model = build_model(
        tods,
        kind,
        pointing=pointing,
        smearing=smearing,
        scenario=scenario,
        noise=noise,
        noise_estimates=correlated_estimates(
            tods, noise_estimates(tods, noise_estimate), noise, scenario
        ),
        noise_offset_sd_mk=noise_offset_sd_mk,
    )
    fit = fit_map(model)
    truth = truth_from_attrs(model)
    table = format_table(fit, truth)
    mcmc, info = run_nuts(
        model,
        chains=chains,
        draws=draws,
        warmup=warmup,
        seed=seed,
        progress=progress,
        map_result=fit,
        program_cache=program_cache,
    )
    idata = to_inference_data(model, mcmc, info)
    df, diag = summarize(idata)
    fisher = fisher_bounds(model, fit["_vec"])
    if verbose:
        print(table)
        print(df[["mean", "sd", "hdi_3%", "hdi_97%", "r_hat", "ess_bulk", "ess_tail"]].to_string())
        print(
            f"divergences: {diag['divergences']}   converged (R-hat <= {R_HAT_MAX:g}, "
            f"ESS >= {ESS_MIN:g}, no divergence): {converged(diag)}"
        )
        print("NUTS time: " + ", ".join(f"{k} {v:.1f}" for k, v in info["timing"].items()))
    inputs = inputs_record(model.transits)
    header = {
        "model": model.kind,
        "pointing": model.pointing,
        "noise": model.noise_record(),
        "inputs": inputs,
    }
    signals = model.model_signal(fit["_vec"])
    # all or nothing: the products are written to temporaries, then renamed together
    # (signals held back), between a record that they are being written and one of
    # their checksums, so that a rerun resumes, or redoes what a killed run left
    write_product_record(
        out_dir, "sample", stem, {"identity": identity, "writer": os.getpid(), "outputs": None}
    )
    with atomic_group(list(paths.values())) as tmps:
        tmp = dict(zip(paths, tmps, strict=True))
        write_posterior(idata, tmp["posterior"], force=True)
        write_summary(df, diag, info, header, tmp["summary"], tmp["summary_json"], force=True)
        write_fit(tmp["fit"], fit, inputs, table, force=True)
        write_fisher(tmp["fisher"], fisher, header, force=True)
        write_map_model(tmp["map_model"], model.transits, signals, truth, force=True)
    outputs = {p.name: sha256_file(p) for p in paths.values()}
    write_product_record(out_dir, "sample", stem, {"identity": identity, "outputs": outputs})
    return paths


def _sample_identity(tods, **settings) -> dict:
    """What makes a sample run this one: its settings, its input files by SHA-256."""

    def value(v):
        if isinstance(v, list | tuple):
            return [value(x) for x in v]
        if isinstance(v, str | Path) and Path(v).is_file():
            return {"sha256": sha256_file(v)}
        return v

    return {"tods": value(list(tods)), **{k: value(v) for k, v in settings.items()}}
