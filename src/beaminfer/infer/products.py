"""What the inference commands start from: the model of some TODs, its priors, the cache.

The files the inference writes are owned by :mod:`beaminfer.formats`
(:mod:`~beaminfer.formats.products`, :mod:`~beaminfer.formats.posterior`).
"""

from __future__ import annotations

from beaminfer.config.scenario import Priors, embedded_scenario, load
from beaminfer.errors import BeamInferError
from beaminfer.formats.tod import load_transits
from beaminfer.infer.models import BeamModel
from beaminfer.infer.noise_cov import noise_spec
from beaminfer.infer.programs import ProgramCache
from beaminfer.runtime import enable_compile_cache as enable_jax_cache


def enable_compile_cache() -> ProgramCache:
    """JAX's persistent compilation cache, and a cache of traced NUTS programs, in the
    user's cache folder (:func:`beaminfer.runtime.cache_root`).

    Returns
    -------
    ProgramCache
        Pass it to :func:`~beaminfer.infer.sample.run_nuts`; memory only where the
        cache folder cannot be made.
    """
    root = enable_jax_cache()
    return ProgramCache(root / "programs" if root is not None else None)


def priors_for(transits, scenario_path: str | None) -> Priors:
    """Priors from ``scenario_path``, else from the scenario the first TOD embeds, else defaults.

    Parameters
    ----------
    transits : sequence of TransitData
        The fitted transits.
    scenario_path : str or None
        A scenario file whose ``[priors]`` to take.

    Returns
    -------
    Priors
        The priors of the fit.
    """
    if scenario_path:
        return load(scenario_path).priors
    sc = embedded_scenario(transits[0].attrs)
    return sc.priors if sc is not None else Priors()


def build_model(
    tods,
    kind: str,
    *,
    pointing=False,
    smearing=False,
    scenario=None,
    noise: str | None = None,
    noise_estimates=None,
    noise_offset_sd_mk: float = 0.0,
) -> BeamModel:
    """The beam model of some TOD files (a joint fit when several).

    Parameters
    ----------
    tods : sequence of path-like or Dataset
        The transits.
    kind : {"elliptical", "circular"}
        The beam model.
    pointing, smearing : bool
        Model per-ring pointing offsets, rotation smearing.
    scenario : str or None
        See :func:`priors_for`.
    noise : {"white", "correlated", "auto"} or None
        The noise model (None, ``"auto"``: correlated where f_knee > 0).
    noise_estimates : sequence or None
        Per TOD, None (its attributes) or ``(source, estimate dict)`` of a
        ``beaminfer noise`` file, whose white level, f_knee and slope are used.
    noise_offset_sd_mk : float
        Marginalised per-ring offset's prior sd (mK; 0: none; ring mode, correlated).

    Returns
    -------
    BeamModel
        The model, ready to fit or sample.
    """
    transits = load_transits(tods)
    planets = {t.planet for t in transits}
    if len(planets) > 1:
        raise BeamInferError(f"a joint fit shares one beam and one planet; got {sorted(planets)}")
    estimates = list(noise_estimates) if noise_estimates else [None] * len(transits)
    if len(estimates) != len(transits):
        raise BeamInferError(f"{len(estimates)} noise estimates for {len(transits)} TOD files")
    specs = tuple(
        noise_spec(t.attrs, t.time_s)
        if e is None
        else noise_spec(t.attrs, t.time_s, estimate=e[1], source=str(e[0]))
        for t, e in zip(transits, estimates, strict=True)
    )
    return BeamModel(
        kind,
        transits,
        priors=priors_for(transits, scenario),
        pointing=pointing,
        smearing=smearing,
        noise=noise or "auto",
        noise_specs=specs,
        noise_offset_sd_mk=noise_offset_sd_mk,
    )
