"""Batched MAP fits: one compiled, vectorized Levenberg-Marquardt program for many models.

:func:`~beaminfer.infer.fit.fit_map` builds and jits each model's objective
(``BeamModel.map_objective``) and runs SciPy's MINPACK on it: for the seconds-long
fits of a validation ensemble the tracing and compilation of every new model (and of
every new sample count) cost more than the fit. :func:`fit_map_batched` fits a list of
models of one structure with one program traced once per structure, padded sample
count (:func:`~beaminfer.infer.batched.bucket_length`) and batch size, and kept in
the caller's :class:`~beaminfer.infer.programs.ProgramCache`: the same regularised
least squares (data residuals and the prior's ``(theta - mean)/sd``), minimised by
Levenberg-Marquardt with Marquardt's diagonal scaling, vmapped over the fits, then
the Gauss-Newton covariance, chi2, effective parameters and DOF, the reported
parameters with their delta-method errors, and fit_map's checks. The record has
fit_map's keys and meaning; it converges to the same minimum (to the tolerances).
White-noise models, and correlated ones whose likelihood is per-ring blocks (padded to a
bucket of rings and samples per ring, :func:`~beaminfer.infer.batched.common_blocks`:
the pads whiten to 0, so one program serves detectors of similar size); an every-circle
(series) correlated model is fitted by fit_map.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.provenance import version_record
from beaminfer.infer.batched import (
    check_structure,
    common_blocks,
    common_lengths,
    pad_likelihood,
    paddable,
)
from beaminfer.infer.fit import delta_method, fit_map, reported_vector_fn
from beaminfer.infer.models import BeamModel
from beaminfer.infer.programs import ProgramCache, structure
from beaminfer.infer.record import fit_record

#: Levenberg-Marquardt iterations at most, and its relative tolerances on step and cost
MAX_ITER = 100
XTOL = 1e-12
FTOL = 1e-12


def _solver(model: BeamModel):
    """(one fit's) arrays, mean, sd, x0 -> solution, covariance and what the record needs."""
    reported_fn = reported_vector_fn(model)
    n_params = model.n_params

    def residuals(vec, arrays, mean, sd):
        return jnp.concatenate([model.padded_data_residuals(vec, arrays), (vec - mean) / sd])

    jac_fn = jax.jacfwd(residuals)

    def solve(arrays, mean, sd, x0):
        def cost(v):
            r = residuals(v, arrays, mean, sd)
            return r @ r

        def body(s):
            v, lam, c, _, it, _ = s
            j = jac_fn(v, arrays, mean, sd)
            r = residuals(v, arrays, mean, sd)
            a, g = j.T @ j, j.T @ r
            d = jnp.diag(a)
            step = -jnp.linalg.solve(a + lam * jnp.diag(jnp.maximum(d, 1e-300)), g)
            c_new = cost(v + step)
            better = c_new < c
            v_next = jnp.where(better, v + step, v)
            small_step = jnp.linalg.norm(step) <= XTOL * (jnp.linalg.norm(v) + XTOL)
            small_gain = better & (c - c_new <= FTOL * c)
            done = small_step | small_gain
            lam = jnp.where(better, jnp.maximum(lam / 3.0, 1e-12), lam * 4.0)
            return v_next, lam, jnp.where(better, c_new, c), done, it + 1, better

        def cond(s):
            return (~s[3]) & (s[4] < MAX_ITER)

        init = (x0, jnp.asarray(1e-3), cost(x0), jnp.asarray(False), 0, jnp.asarray(True))
        v, _, c, done, it, _ = jax.lax.while_loop(cond, body, init)
        j = jac_fn(v, arrays, mean, sd)
        cov = jnp.linalg.inv(j.T @ j)
        jd = j[:-n_params]
        chi2 = jnp.sum(model.padded_data_residuals(v, arrays) ** 2)
        p_eff = jnp.trace(jd.T @ jd @ cov)
        vals = reported_fn(v)
        return {
            "vec": v,
            "cov": cov,
            "chi2": chi2,
            "p_eff": p_eff,
            "converged": done,
            "n_iter": it,
            "values": vals,
            "jacobian": jax.jacfwd(reported_fn)(v),
        }

    return solve


def _program(model: BeamModel, batch: int, cache: ProgramCache):
    """The jitted, vmapped solver of this structure, padded length and batch size."""
    key = ("map-lm", structure(model), int(batch), MAX_ITER, XTOL, FTOL)
    if key not in cache.programs:
        cache.programs[key] = jax.jit(jax.vmap(_solver(model)))
    return cache.programs[key]


def fit_map_batched(
    models: list[BeamModel],
    *,
    strict: bool = True,
    batch_size: int | None = None,
    program_cache: ProgramCache | None = None,
    errors: str = "raise",
) -> list:
    """MAP fits of several models of one structure in one vectorized program.

    Parameters
    ----------
    models : list of BeamModel
        Models sharing :func:`~beaminfer.infer.programs.structure` apart from their
        sample counts and ring-block shapes (a one-line error otherwise); white noise or
        per-ring correlated blocks (every-circle correlated models are fitted one at a
        time by :func:`~beaminfer.infer.fit.fit_map`).
    strict : bool
        As fit_map's: refuse a fit whose data do not constrain the beam or whose
        beam is too wide for the patch.
    batch_size : int, optional
        Fits per compiled program (None: all); the last batch is filled up with
        repeats of its last model.
    program_cache : ProgramCache, optional
        Where the compiled solver is kept (in memory); None compiles it for this call.
    errors : {"raise", "return"}
        A failed fit raises, or its place in the result holds the exception
        (:class:`~beaminfer.errors.BeamInferError`: diverged, unconstrained, patch too
        small), so that the other fits are kept.

    Returns
    -------
    list
        One fit_map record per model (``_vec`` and ``_cov`` included; ``n_evaluations``
        counts LM iterations), or the exception of a failed fit with ``errors="return"``.

    Raises
    ------
    BeamInferError
        Models of different structures, or (``errors="raise"``) a failed fit.
    """
    if errors not in ("raise", "return"):
        raise BeamInferError(f"errors must be 'raise' or 'return', got {errors!r}")
    models = list(models)
    if not all(paddable(m) for m in models):  # every-circle series factors: fit_map each
        return [_one(fit_map, m, strict, errors) for m in models]
    check_structure(models)
    cache = ProgramCache() if program_cache is None else program_cache
    size = batch_size or len(models)
    out = []
    for start in range(0, len(models), size):
        group = models[start : start + size]
        out += _fit_group(group + [group[-1]] * (size - len(group)), len(group), strict, cache)
    if errors == "raise":
        for r in out:
            if isinstance(r, Exception):
                raise r
    return out


def _one(fn, model, strict, errors):
    try:
        return fn(model, strict=strict)
    except BeamInferError as exc:
        if errors == "raise":
            raise
        return exc


def _fit_group(models: list[BeamModel], n_real: int, strict: bool, cache: ProgramCache) -> list:
    """One batch of fits: pad, stack, solve; records (or exceptions) of the first n_real."""
    t0 = time.perf_counter()
    lengths, blocks = common_lengths(models), common_blocks(models)
    padded = [pad_likelihood(m, lengths, blocks) for m in models]
    stack = lambda *xs: jnp.stack(xs)  # noqa: E731
    arrays = jax.tree.map(
        stack,
        *[[{k: jnp.asarray(v) for k, v in a.items()} for a in p.likelihood_arrays] for p in padded],
    )
    priors = [m.prior_vectors() for m in models]
    mean = jnp.stack([jnp.asarray(p[0]) for p in priors])
    sd = jnp.stack([jnp.asarray(p[1]) for p in priors])
    x0 = jnp.stack([jnp.asarray(m.initial_vector()) for m in models])
    # the solver's model: the padded lengths are what it was traced for
    solve = _program(padded[0], len(models), cache)
    res = jax.device_get(solve(arrays, mean, sd, x0))
    wall = (time.perf_counter() - t0) / len(models)
    stamp = version_record()
    return [_record(models[i], res, i, strict, stamp, wall) for i in range(n_real)]


def _record(model: BeamModel, res: dict, i: int, strict: bool, stamp: dict, wall: float):
    """fit_map's record of fit ``i`` of a solved batch (or the check's exception)."""
    vec = np.asarray(res["vec"][i], dtype=float)
    cov = np.asarray(res["cov"][i], dtype=float)
    if not (np.all(np.isfinite(vec)) and np.all(np.isfinite(cov))):
        return BeamInferError("MAP fit diverged (non-finite parameters)")
    try:
        return fit_record(
            model,
            vec=vec,
            cov=cov,
            chi2=float(res["chi2"][i]),
            p_eff=float(res["p_eff"][i]),
            params=delta_method(
                {k: v[i] for k, v in res["values"].items()},
                {k: v[i] for k, v in res["jacobian"].items()},
                cov,
            ),
            converged=res["converged"][i],
            n_evaluations=res["n_iter"][i],
            wall_time_s=wall,
            strict=strict,
            stamp=stamp,
            engine="lm-batched",
        )
    except BeamInferError as exc:
        return exc


__all__ = ["fit_map_batched"]
