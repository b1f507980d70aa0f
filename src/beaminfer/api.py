"""The public Python API: simulate, read, fit, sample, hand the model to NumPyro, T_b budget.

These few functions are what a script uses; they are re-exported at the top level
(``beaminfer.fit``, ...) and imported only when first used, so ``import beaminfer``
stays fast and changes no global state. Each wraps the library functions the
commands use (:mod:`beaminfer.simulate`, :mod:`beaminfer.infer`,
:mod:`beaminfer.products.budget`) and gives the same numbers for the same inputs and
seeds. Everything else in the package is internal and may change.

The JAX functions switch JAX to 64-bit floats first
(:func:`beaminfer.runtime.enable_float64`), as the commands do; :func:`sample` also
switches on the user cache of compiled programs (``~/.cache/beaminfer``) unless
``cache=False``.

Units: angles in arcmin (``sigma_arcmin``, ``x_star``, ``y_star``) and degrees
(``eps_deg``), signals and ``r_k_mk`` in mK, temperatures in K; see
docs/conventions.md and docs/api.md.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from beaminfer.beams import registry

#: the beam models :func:`fit`, :func:`sample` and :func:`numpyro_model` take
#: (``hermite<n>``: the elliptical Gaussian times a Gauss-Hermite series of order n;
#: ``hermite<n>w``: plus a free radial wing profile)
MODELS = registry.KINDS


def _scenario(scenario):
    from beaminfer.config.scenario import Scenario, load

    return scenario if isinstance(scenario, Scenario) else load(scenario)


def _as_list(tods) -> list:
    import xarray as xr

    if isinstance(tods, str | Path | xr.Dataset):
        return [tods]
    return list(tods)


def _model(tods, model, pointing, smearing, scenario):
    from beaminfer.infer.products import build_model
    from beaminfer.runtime import enable_float64

    enable_float64()
    return build_model(
        _as_list(tods), model, pointing=pointing, smearing=smearing, scenario=scenario
    )


def simulate_scenario(scenario, seed: int | None = None) -> list:
    """Simulate every transit a scenario asks for, in memory (no file is written).

    Parameters
    ----------
    scenario : path-like or Scenario
        A scenario TOML file (docs/scenarios.md) or a parsed
        :class:`~beaminfer.config.scenario.Scenario`.
    seed : int, optional
        Noise and pointing-error seed; the scenario's ``seed`` by default. The same
        seed gives the same arrays as ``beaminfer simulate --seed``.

    Returns
    -------
    list of xarray.Dataset
        One TOD per transit, in the scenario's order (planets, then transits), as
        ``beaminfer simulate`` writes them (docs/tod_format.md): ``total_mk`` (mK),
        the pointing in arcmin, the truth in the attributes.

    Raises
    ------
    BeamInferError
        A bad scenario, or a transit the mission does not have.
    """
    from beaminfer.errors import BeamInferError
    from beaminfer.simulate.mission import build_geometry
    from beaminfer.simulate.run import simulate_transit
    from beaminfer.simulate.transits import find_transits

    sc = _scenario(scenario)
    seed = sc.seed if seed is None else int(seed)
    geom = build_geometry(sc)
    h = math.radians(sc.scanning.patch_half_width_deg)
    out = []
    for planet in sc.targets.planets:
        found = find_transits(geom, planet, sc.beam.x_star, h)
        for k in sc.targets.transits:
            if k > len(found):
                raise BeamInferError(
                    f"targets.transits: {planet} has only {len(found)} transit(s) in this "
                    f"mission, transit {k} asked for"
                )
            out.append(simulate_transit(sc, geom, planet, k, found[k - 1], seed))
    return out


def read_tod(path):
    """Read and check a TOD file.

    Parameters
    ----------
    path : path-like
        A netCDF TOD file of ``beaminfer simulate`` (docs/tod_format.md).

    Returns
    -------
    xarray.Dataset
        The TOD, loaded into memory (no file handle left open); its data matched
        their recorded checksum.

    Raises
    ------
    TODError
        Missing, unreadable, malformed or edited file (a one-line message).
    """
    from beaminfer.formats.tod import read_tod as _read

    return _read(path)


def fit(
    tods,
    model: str = "elliptical",
    *,
    pointing: bool = False,
    smearing: bool = False,
    scenario=None,
) -> dict:
    """MAP fit with Hessian errors and chi2/DOF, as ``beaminfer fit`` (paper Table 2).

    Parameters
    ----------
    tods : path-like, Dataset, or a sequence of them
        The transits; several are fitted jointly (one beam, one planet, one r_k
        per transit).
    model : {"elliptical", "circular"}
        The beam model (docs/inference.md).
    pointing : bool
        Also fit per-ring spin-axis pointing offsets (needs the TOD's ``jac_*``).
    smearing : bool
        Average the beam over each sample's rotation (needs ``smear_*``).
    scenario : path-like, optional
        Take the ``[priors]`` of this scenario file (default: the TOD's own).

    Returns
    -------
    dict
        ``params``: each reported parameter (``sigma_arcmin``, ``r``, ``eps_deg``,
        ``x_star``, ``y_star`` in arcmin/deg; ``r_k_mk`` in mK) with its value and
        Hessian error; ``chi2``, ``dof``, ``chi2_dof``; ``contraction`` and
        ``warnings`` (the data checks); ``natural`` (the MAP vector of the natural
        parameters, names and values) and ``covariance``; as the fit JSON of
        ``beaminfer fit``. ``_vec`` and ``_cov`` hold the MAP vector and covariance
        as arrays.

    Raises
    ------
    BeamInferError
        Bad TODs or options, data that do not constrain the beam, a diverged fit.
    """
    from beaminfer.infer.fit import fit_map

    return fit_map(_model(tods, model, pointing, smearing, scenario))


def sample(
    tods,
    model: str = "elliptical",
    *,
    pointing: bool = False,
    smearing: bool = False,
    scenario=None,
    chains: int | None = None,
    draws: int | None = None,
    warmup: int | None = None,
    seed: int = 0,
    progress: bool = False,
    cache: bool = True,
):
    """NUTS posterior of the beam, as ``beaminfer sample`` computes it.

    The sampler starts from the MAP fit and runs in coordinates whitened about it
    (theta = MAP + L z, L L^T the MAP covariance; the prior is unchanged), which is
    the same posterior as :func:`numpyro_model`'s, sampled faster.

    Parameters
    ----------
    tods : path-like, Dataset, or a sequence of them
        The transits (several: a joint fit).
    model : {"elliptical", "circular"}
        The beam model.
    pointing, smearing : bool
        As :func:`fit` takes them.
    scenario : path-like, optional
        Take the ``[priors]`` of this scenario file.
    chains, draws, warmup : int, optional
        Chains, draws per chain and warmup iterations per chain; the command's
        defaults (:data:`beaminfer.constants.NUTS_CHAINS`, ...) when None.
    seed : int
        The sampler's seed; the same seed gives the same draws as
        ``beaminfer sample --seed``.
    progress : bool
        Show a progress bar.
    cache : bool
        Keep JAX's compiled programs and the traced NUTS programs in the user cache
        folder (the next run skips compilation); False: memory only.

    Returns
    -------
    arviz.InferenceData
        ``posterior`` (natural parameters ``dx_arcmin, dy_arcmin, log_sigma, g1, g2,
        log_r_k``, reported ``sigma_arcmin, r, eps_deg, x_star, y_star, r_k_mk``),
        ``sample_stats``, ``log_likelihood`` (per ring), ``observed_data``; write it
        with ``idata.to_netcdf`` or hand it to :func:`tb_budget`.

    Raises
    ------
    BeamInferError
        Bad TODs, options or settings.
    """
    from beaminfer.constants import NUTS_CHAINS, NUTS_DRAWS, NUTS_WARMUP
    from beaminfer.errors import BeamInferError
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.sample import run_nuts, to_inference_data

    chains = NUTS_CHAINS if chains is None else int(chains)
    draws = NUTS_DRAWS if draws is None else int(draws)
    warmup = NUTS_WARMUP if warmup is None else int(warmup)
    for name, value, lo in (("chains", chains, 1), ("draws", draws, 10), ("warmup", warmup, 10)):
        if value < lo:
            raise BeamInferError(f"{name} must be >= {lo}, got {value}")
    bm = _model(tods, model, pointing, smearing, scenario)
    program_cache = None
    if cache:
        from beaminfer.infer.products import enable_compile_cache

        program_cache = enable_compile_cache()
    result, info = run_nuts(
        bm,
        chains=chains,
        draws=draws,
        warmup=warmup,
        seed=seed,
        progress=progress,
        map_result=fit_map(bm),
        program_cache=program_cache,
    )
    return to_inference_data(bm, result, info)


def numpyro_model(
    tods,
    model: str = "elliptical",
    *,
    pointing: bool = False,
    smearing: bool = False,
    scenario=None,
):
    """The plain NumPyro model of some TODs, for your own sampler.

    ``model_fn(**model_kwargs)`` is a NumPyro model in the natural parameters, with
    their Gaussian priors (docs/inference.md): ``dx_arcmin, dy_arcmin`` (centroid
    offset from the design, arcmin), ``log_sigma`` (ln of sigma = sqrt(sigma_+
    sigma_-) in arcmin), ``g1, g2`` (ellipticity, elliptical model only; r = e^|g|,
    eps = arg(g)/2) and ``log_r_k`` (one per transit, ln mK); pointing offsets
    ``offset_<i>`` (arcmin, per ring) with ``pointing``. The reported parameters
    ``sigma_arcmin, r, eps_deg, x_star, y_star, r_k_mk`` are deterministic sites.
    The likelihood ``obs_<i>`` is Gaussian white noise with the TOD's sigma.

    ``beaminfer``'s own sampler (:func:`sample`) runs this posterior in
    coordinates whitened about the MAP (theta = MAP + L z); this function gives the
    model without that, so ``numpyro.infer.MCMC(NUTS(model_fn)).run(key,
    **model_kwargs)`` samples the same posterior directly. The parameters' scales
    differ by orders of magnitude and log_sigma and log_r_k are correlated: use
    ``NUTS(model_fn, dense_mass=True)`` and a few hundred warmup iterations.

    Parameters
    ----------
    tods : path-like, Dataset, or a sequence of them
        The transits.
    model : {"elliptical", "circular"}
        The beam model.
    pointing, smearing : bool
        As :func:`fit` takes them.
    scenario : path-like, optional
        Take the ``[priors]`` of this scenario file.

    Returns
    -------
    tuple
        ``(model_fn, model_kwargs)``: the callable model and the keyword arguments
        to run it with (the data arrays, passed as arguments so that JAX traces
        them rather than folding them into the compiled program).

    Examples
    --------
    >>> import jax, beaminfer
    >>> from numpyro.infer import MCMC, NUTS
    >>> fn, kw = beaminfer.numpyro_model("jupiter_1.nc")  # doctest: +SKIP
    >>> mcmc = MCMC(NUTS(fn, dense_mass=True), num_warmup=300, num_samples=500)
    >>> mcmc.run(jax.random.PRNGKey(0), **kw)  # doctest: +SKIP
    """
    bm = _model(tods, model, pointing, smearing, scenario)
    return bm, {"arrays": bm.arrays, "whitening": None}


def _beam_draws(posterior, tmp: Path):
    """BeamDraws of a posterior file, or of an InferenceData (written to ``tmp`` first)."""
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.products.budget import draws_from_posterior

    if isinstance(posterior, str | Path):
        return draws_from_posterior(posterior)
    if not hasattr(posterior, "posterior"):
        from beaminfer.products.budget import BudgetError

        raise BudgetError(
            f"expected an InferenceData or a posterior file, got {type(posterior).__name__}"
        )
    path = tmp / f"posterior_{len(list(tmp.iterdir()))}.nc"
    write_posterior(posterior, path)
    return draws_from_posterior(path)


def tb_budget(posteriors, **options) -> dict:
    """The planet's brightness temperature and its error budget (paper Sect. 3.1).

    T_b = c r_k <d>^2 Omega_main / ((1 - f_sl) A), pushed forward draw by draw
    from the beam posterior, with the calibration, sidelobe, radius and distance
    errors as independent sources (docs/budget.md).

    Parameters
    ----------
    posteriors : InferenceData, path-like, or a sequence of them
        Posteriors of :func:`sample` or posterior files of ``beaminfer sample``.
    **options
        As :func:`beaminfer.products.budget.tb_budget` takes them:
        ``calibration`` (1-sigma relative error of the temperature scale, 0.01 by
        default), ``calibration_factor``, ``sidelobe_fraction`` (f_sl) and
        ``sidelobe_rel_error``, ``radius_error_scale``, ``distance_error_km``,
        ``disc``, ``same_tb``, ``exclude``, ``presets``, ``n_mc``, ``seed``.

    Returns
    -------
    dict
        ``targets``: one entry per transit (then per planet with ``same_tb``) with
        ``t_b_k`` (``central``, ``mean``, ``median``, ``sd``, ``ci68``, ``ci95``, in
        K), ``relative_error`` (sd of ln T_b) and ``rows`` (each source's share of
        var(ln T_b)); ``inputs``, ``posteriors``, ``notes``. Print it with
        :func:`beaminfer.products.budget.format_budget`.

    Raises
    ------
    BudgetError
        A posterior without r_k or sigma, or a bad option.
    """
    from beaminfer.products.budget import tb_budget as _budget

    single = isinstance(posteriors, str | Path) or hasattr(posteriors, "posterior")
    items = [posteriors] if single else list(posteriors)
    with tempfile.TemporaryDirectory(prefix="beaminfer-budget-") as tmp:
        draws = [_beam_draws(p, Path(tmp)) for p in items]
    return _budget(draws, **options)


def _posterior_paths(posteriors, tmp: Path) -> list[Path]:
    """Paths of posterior files; InferenceData objects are written to ``tmp`` first."""
    from beaminfer.formats.posterior import write_posterior

    single = isinstance(posteriors, str | Path) or hasattr(posteriors, "posterior")
    paths = []
    for k, p in enumerate([posteriors] if single else list(posteriors)):
        if isinstance(p, str | Path):
            paths.append(Path(p))
        else:
            name = p.posterior.attrs.get("model", "model")
            pointing = "_pointing" if int(p.posterior.attrs.get("pointing", 0)) else ""
            path = tmp / str(k) / f"posterior_{name}{pointing}.nc"
            path.parent.mkdir()
            write_posterior(p, path)
            paths.append(path)
    return paths


def window(
    posteriors,
    lmax: int,
    *,
    sidelobe_fraction: float | None = None,
    sidelobe_rel_error: float | None = None,
    seed: int = 0,
) -> dict:
    """The beam window function B_l of posterior draws, its bands and eigenmodes.

    For each draw the azimuthally symmetrised window of the main beam (B_0 = 1), then
    the median and 68/95 % bands of B_l and B_l^2, sigma(B_l^2)/B_l^2 and the first
    eigenmodes of the covariance of B_l over draws (docs/window.md).

    Parameters
    ----------
    posteriors : InferenceData, path-like, or a sequence of them
        Posteriors of one beam fit (:func:`sample`, or ``beaminfer sample`` files).
    lmax : int
        Largest multipole (>= 2; B_l^2 must reach 1e-3 by lmax).
    sidelobe_fraction : float, optional
        f_sl: the window of main beam plus far sidelobes, normalised over 4 pi.
    sidelobe_rel_error : float, optional
        1-sigma relative error of f_sl, drawn per posterior draw.
    seed : int
        Seed of the f_sl draws.

    Returns
    -------
    WindowResult
        :class:`~beaminfer.products.window.pipeline.WindowResult`: ``stats`` (``bl`` and
        ``bl2`` quantiles per l, ``frac_err_bl2``, eigenmodes), ``truth`` (the input beam's
        B_l where the posterior embeds its scenario, else None), ``truth_check``,
        ``settings``, ``n_draws``, ``notes``.
    """
    from beaminfer.products.window.products import window_result

    with tempfile.TemporaryDirectory(prefix="beaminfer-window-") as tmp:
        return window_result(
            _posterior_paths(posteriors, Path(tmp)),
            lmax=lmax,
            sidelobe_fraction=sidelobe_fraction,
            sidelobe_rel_error=sidelobe_rel_error,
            seed=seed,
        )


def compare(posteriors):
    """PSIS-LOO comparison of beam models fitted to the same TODs (leave one ring out).

    Parameters
    ----------
    posteriors : sequence of InferenceData or path-like
        At least two posteriors of different models (:func:`sample` with ``model=``).

    Returns
    -------
    beaminfer.products.compare.compute.Comparison
        ``table`` (ArviZ's comparison: elpd_loo, se, d_loo, dse, weight, p_loo),
        the Pareto k's per ring and ``selected``: among the models within 2 dse of the
        best, the richest (:func:`beaminfer.products.compare.select_model`; whether the
        simpler ones' window and r_k Omega_sphere agree with its is recorded).
        ``beaminfer.products.compare.compute.format_table`` prints it.
    """
    from beaminfer.products.compare.compute import compare_posteriors
    from beaminfer.products.compare.read import read_posteriors

    with tempfile.TemporaryDirectory(prefix="beaminfer-compare-") as tmp:
        named = read_posteriors(_posterior_paths(posteriors, Path(tmp)))
        return compare_posteriors([(name, idata) for name, idata, _ in named])


__all__ = [
    "MODELS",
    "compare",
    "fit",
    "numpyro_model",
    "read_tod",
    "sample",
    "simulate_scenario",
    "tb_budget",
    "window",
]
