"""Batched NUTS: fits of one model structure advance together in one vectorized program.

:func:`run_nuts_batched` is :func:`~beaminfer.infer.sample.run_nuts` for a list of
models: each is whitened on its MAP fit, and the fits run NumPyro's NUTS kernel
together through the programs of :mod:`beaminfer.infer.programs`, vmapped over a
leading axis of fits (the data arrays, the whitening, the seeds and the starting
points stacked along it). Per-fit dispatch, tracing and compilation are then paid
once per batch instead of once per fit; on a GPU the batch fills the device.

Each fit gets the keys and starting points one-at-a-time sampling gives it for
its seed, so its chains are those of ``run_nuts(model, seed=seed)`` up to the
floating-point order of the vectorized arithmetic and the padding (below): the
same posterior.

What a batch must share
-----------------------
Everything the traced program depends on besides its array arguments
(:func:`beaminfer.infer.programs.structure`): model kind, pointing and smearing
options, smearing nodes, nominal beam centre, parameter layout, rings per transit.
A list that differs in any of these is refused with a one-line
:class:`~beaminfer.errors.BeamInferError`. The likelihood's sample counts (fixed by
each fit's pruning, :meth:`~beaminfer.infer.models.BeamModel.whiten`) may differ:
each transit's arrays are padded to a common length with samples whose model is 0
for any parameter (a constant term of the log-density, as ``whiten``'s own padding).
A correlated-noise model's per-ring blocks (:func:`~beaminfer.infer.noise_cov.ring_whiteners`)
are padded too, to a bucket of rings and of samples per ring (:func:`block_bucket`): the
rings and entries added have a zero whitener, mask, shift and log-determinant, so they
add exactly 0 to the log-likelihood, and detectors of similar size share one compiled
program. The every-circle series factors (``q_*``) are not padded (one fit per program).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from beaminfer.constants import NUTS_CHAINS, NUTS_DRAWS, NUTS_WARMUP
from beaminfer.errors import BeamInferError
from beaminfer.infer.first_use import FirstUse, program_name
from beaminfer.infer.models import PAD_TO, BeamModel
from beaminfer.infer.programs import ProgramCache, Programs, run_batched_chains, structure
from beaminfer.infer.sample import NutsDraws, _initial_params

#: how :func:`run_nuts_batched` makes the fits' likelihood lengths equal
PADDINGS = ("bucket", "max", "exact")
#: the names of :func:`~beaminfer.infer.programs.structure`'s entries (for error messages)
STRUCTURE_FIELDS = (
    "model kind",
    "pointing",
    "smearing",
    "smearing nodes",
    "nominal x_star",
    "nominal y_star",
    "number of parameters",
    "rings per transit (pointing model; else the number of transits)",
    "likelihood sample counts",
)
#: where the likelihood sample counts sit in the structure (padded to a common length)
LENGTHS = 8
#: where a correlated model's noise-factor shapes sit in the structure (ring blocks padded)
NOISE_SHAPES = 10
#: ring blocks are padded to a :func:`block_bucket` of this many rings ...
RING_UNIT = 8
#: ... and of this many samples per ring
BLOCK_UNIT = 4
#: the ring-block arrays of :func:`~beaminfer.infer.noise_cov.ring_whiteners` (rings first)
BLOCK_KEYS = ("w_index", "w_mask", "w_inv", "w_shift", "w_half_logdet", "w_count")


class JittedPrograms(dict):
    """A :class:`~beaminfer.infer.programs.ProgramCache`'s programs, called through ``jax.jit``.

    A program loaded from disk (or just exported) is an ``Exported.call``: called as
    it is, every call traces the exported function again (about 4 to 8 ms of Python,
    17 calls per fit: 5 to 10 % of a validation simulation); ``jax.jit`` keeps that
    trace. The computation is the same (the draws are the same to the bit:
    tests/infer/test_batched_nuts.py). Entries that are not NUTS programs are kept as they are.
    """

    def __init__(self, entries=()):
        super().__init__()
        for key, value in dict(entries).items():
            self[key] = value

    def __setitem__(self, key, value):
        if isinstance(value, Programs):
            value = Programs(jax.jit(value.init), jax.jit(value.chunk), value.chunk_length)
        super().__setitem__(key, value)


def use_jitted_programs(cache: ProgramCache | None) -> ProgramCache | None:
    """Make ``cache`` keep its NUTS programs as :class:`JittedPrograms` (in place; idempotent).

    Parameters
    ----------
    cache : ProgramCache or None
        The cache (None: nothing to do).

    Returns
    -------
    ProgramCache or None
        ``cache``.
    """
    if cache is not None and not isinstance(cache.programs, JittedPrograms):
        cache.programs = JittedPrograms(cache.programs)
    return cache


def default_batch_size(n_fits: int) -> int:
    """Fits per compiled program for ``n_fits`` fits on JAX's default device.

    On a GPU (or TPU) all of them: the batch fills the device. On a CPU one: NUTS
    advances a batch in lockstep (each iteration of the vectorized program costs the
    deepest tree of any chain in it) and the arithmetic already fills a core, so
    batching costs more than the per-fit dispatch it saves (docs/benchmarks.md).

    Parameters
    ----------
    n_fits : int
        Fits to run.

    Returns
    -------
    int
        The batch size.
    """
    import jax

    return max(1, n_fits) if jax.default_backend() != "cpu" else 1


def check_structure(models: list[BeamModel], *, lengths: bool = False) -> None:
    """Refuse, with one line, models that cannot share one batched program.

    Parameters
    ----------
    models : list of BeamModel
        The fits of one batch.
    lengths : bool
        Also require the same likelihood sample counts (else they are padded).

    Raises
    ------
    BeamInferError
        No model, or a model whose structure differs from the first's; the message
        names the fit and what differs.
    """
    if not models:
        raise BeamInferError("batched NUTS needs at least one model")
    ref = _comparable(structure(models[0]), lengths)
    for i, m in enumerate(models[1:], start=1):
        s = _comparable(structure(m), lengths)
        for k in range(max(len(s), len(ref))):
            a, b = (s[k] if k < len(s) else None), (ref[k] if k < len(ref) else None)
            if a == b:
                continue
            field = STRUCTURE_FIELDS[k] if k < len(STRUCTURE_FIELDS) else "noise model"
            raise BeamInferError(
                f"batched NUTS needs one model structure: fit {i} differs from fit 0 "
                f"in its {field} ({a!r} vs {b!r}); run it in another batch"
            )


def _comparable(s: tuple, lengths: bool) -> tuple:
    """A structure with what padding makes equal (sample counts, ring-block shapes)
    blanked, unless ``lengths``."""
    if lengths:
        return s
    s = list(s)
    s[LENGTHS] = None
    if len(s) > NOISE_SHAPES:  # a correlated model: its factors' names, without the shapes
        s[NOISE_SHAPES] = tuple(
            tuple(k for k, shape in t if k not in BLOCK_KEYS) + (("w_*",) if _has_blocks(t) else ())
            for t in s[NOISE_SHAPES]
        )
    return tuple(s)


def batch_key(model: BeamModel) -> tuple:
    """The model's :func:`~beaminfer.infer.programs.structure` without what a batch pads
    (the sample counts, the ring-block shapes): models of one key can share a batch."""
    return _comparable(structure(model), lengths=False)


def _has_blocks(shapes) -> bool:
    return any(k in BLOCK_KEYS for k, _ in shapes)


def block_bucket(n: int, unit: int) -> int:
    """``n`` rounded up to a multiple of ``unit`` with at most three significant bits (as
    :func:`bucket_length`: at most 25 % more).

    Parameters
    ----------
    n : int
        Rings, or samples per ring, of a transit's noise blocks.
    unit : int
        :data:`RING_UNIT` or :data:`BLOCK_UNIT`.

    Returns
    -------
    int
        The bucket, >= n.
    """
    units = max(1, math.ceil(n / unit))
    shift = max(0, units.bit_length() - 3)
    return (-(-units >> shift) << shift) * unit


def paddable(model: BeamModel) -> bool:
    """Whether the likelihood arrays can be padded: white noise, or ring blocks only."""
    if model.noise == "white":
        return True
    return all(
        "w_inv" in a and not any(k.startswith("q_") for k in a) for a in model.likelihood_arrays
    )


def block_shapes(model: BeamModel) -> list:
    """Each transit's ring-block shape ``(rings, samples per ring)``; None without blocks."""
    return [
        tuple(int(v) for v in np.shape(a["w_inv"])[:2]) if "w_inv" in a else None
        for a in model.likelihood_arrays
    ]


def common_blocks(models: list[BeamModel], padding: str = "bucket") -> list:
    """The per-transit ring-block shapes a batch of models is padded to (None: none).

    Parameters
    ----------
    models : list of BeamModel
        Models of one structure.
    padding : {"bucket", "max", "exact"}
        The largest shape, each size rounded up to its :func:`block_bucket`; the
        largest; or the models' own.

    Returns
    -------
    list
        One ``(rings, samples per ring)`` or None per transit.
    """
    shapes = [block_shapes(m) for m in models]
    out = []
    for t in range(models[0].n_transits):
        per = [s[t] for s in shapes]
        if any(p is None for p in per):
            out.append(None)
            continue
        r, m = max(p[0] for p in per), max(p[1] for p in per)
        if padding == "bucket":
            r, m = block_bucket(r, RING_UNIT), block_bucket(m, BLOCK_UNIT)
        out.append((r, m))
    return out


def _pad_blocks(arr: dict, shape) -> dict:
    """Ring-block arrays of ``arr`` padded to ``shape`` = (rings, samples per ring) with
    zeros: added rings and entries add exactly 0 to the log-likelihood."""
    r_have, m_have = (int(v) for v in np.shape(arr["w_inv"])[:2])
    r, m = shape
    if r < r_have or m < m_have:
        raise BeamInferError(f"cannot pad ring blocks of {(r_have, m_have)} to {(r, m)}")
    out = {}
    for k in BLOCK_KEYS:
        v = np.asarray(arr[k])
        new = np.zeros((r,) + tuple(m for _ in v.shape[1:]), dtype=v.dtype)
        new[tuple(slice(0, n) for n in v.shape)] = v
        out[k] = jnp.asarray(new)
    return out


def bucket_length(n: int) -> int:
    """The padded length used for ``n`` samples: a multiple of PAD_TO with at most three
    significant bits (512, 1024, 1536, ..., 4096, 5120, 6144, 7168, 8192, 10240, ...),
    so that fits of similar size share a few compiled programs (at most 25 % padding).

    Parameters
    ----------
    n : int
        Samples (already padded or not).

    Returns
    -------
    int
        The bucket's length, >= n.
    """
    units = max(1, math.ceil(n / PAD_TO))
    shift = max(0, units.bit_length() - 3)
    return (-(-units >> shift) << shift) * PAD_TO


def pad_likelihood(model: BeamModel, lengths, blocks=None) -> BeamModel:
    """A copy of a whitened model whose likelihood arrays have the given lengths.

    The samples added repeat the last one with ``dist_corr = 0`` and ``obs = 0``:
    their model is 0 for any parameter, so they add a constant to the log-density
    (as :meth:`~beaminfer.infer.models.BeamModel.whiten`'s padding does). A correlated
    model's ring blocks are padded to ``blocks`` with zero whiteners: no block refers to
    the added samples, and the added rings and entries add exactly 0.

    Parameters
    ----------
    model : BeamModel
        A whitened model (or any model whose likelihood arrays to pad).
    lengths : sequence of int
        One length per transit, each >= its present one.
    blocks : sequence, optional
        One ``(rings, samples per ring)`` (or None) per transit, each >= its present
        ring-block shape (:func:`common_blocks`); None: the blocks as they are.

    Returns
    -------
    BeamModel
        The padded model (``model`` itself where nothing is to add).

    Raises
    ------
    BeamInferError
        A length or block shape below the present one, or series factors (``q_*``),
        which cannot be padded.
    """
    blocks = [None] * len(lengths) if blocks is None else list(blocks)
    out, changed = [], False
    for arr, n, shape in zip(model.likelihood_arrays, lengths, blocks, strict=True):
        have = int(arr["obs"].shape[0])
        if n < have:
            raise BeamInferError(f"cannot pad {have} likelihood samples to {n}")
        same_blocks = shape is None or tuple(np.shape(arr["w_inv"])[:2]) == tuple(shape)
        if n == have and same_blocks:
            out.append(arr)
            continue
        if any(k.startswith("q_") for k in arr):
            raise BeamInferError("every-circle series factors cannot be padded")
        changed = True
        idx = np.concatenate([np.arange(have), np.full(n - have, have - 1)])
        pad = np.arange(n) >= have
        new = {}
        for k, v in arr.items():
            if k == "sigma" or k in BLOCK_KEYS:
                new[k] = v
                continue
            v = np.asarray(v)[..., idx]
            if k in ("dist_corr", "obs"):
                v = np.where(pad, 0.0, v)
            new[k] = jnp.asarray(v)
        if not same_blocks:
            new.update(_pad_blocks(arr, shape))
        out.append(new)
    return dataclasses.replace(model, likelihood_arrays=out) if changed else model


def pad_to_buckets(model: BeamModel) -> BeamModel:
    """The model padded to its own buckets (:func:`bucket_length`, :func:`block_bucket`);
    a model whose arrays cannot be padded (:func:`paddable`) as it is."""
    if not paddable(model):
        return model
    return pad_likelihood(model, common_lengths([model]), common_blocks([model]))


def common_lengths(models: list[BeamModel], padding: str = "bucket") -> list[int]:
    """The per-transit likelihood lengths a batch of whitened models is padded to.

    Parameters
    ----------
    models : list of BeamModel
        Whitened models of one structure.
    padding : {"bucket", "max", "exact"}
        The largest length, rounded up to its :func:`bucket_length`; the largest
        length; or the models' own (they must all be equal).

    Returns
    -------
    list of int
        One length per transit.
    """
    longest = [
        max(int(m.likelihood_arrays[t]["obs"].shape[0]) for m in models)
        for t in range(models[0].n_transits)
    ]
    if padding == "bucket":
        return [bucket_length(n) for n in longest]
    return longest


def run_nuts_batched(
    models: list[BeamModel],
    *,
    chains: int = NUTS_CHAINS,
    draws: int = NUTS_DRAWS,
    warmup: int = NUTS_WARMUP,
    seeds,
    map_results: list[dict] | None = None,
    target_accept: float = 0.8,
    batch_size: int | None = None,
    padding: str = "bucket",
    program_cache: ProgramCache | None = None,
    progress: bool = False,
) -> list[tuple[NutsDraws, dict]]:
    """Run NUTS on several models of one structure together, each started from its MAP fit.

    The batched counterpart of :func:`~beaminfer.infer.sample.run_nuts`: element
    ``i`` of the result is what ``run_nuts(models[i], seed=seeds[i],
    map_result=map_results[i], ...)`` returns, a ``(NutsDraws, info)`` pair that
    :func:`~beaminfer.infer.sample.to_inference_data` takes, with the same
    posterior (same keys and starting points; see the module docstring).

    Parameters
    ----------
    models : list of BeamModel
        Unwhitened models sharing :func:`~beaminfer.infer.programs.structure` apart
        from their sample counts (checked first, before any fit: a one-line error
        names the first fit that differs). They are not changed.
    chains, draws, warmup : int
        Chains per fit (vectorized), draws per chain, warmup iterations per chain.
    seeds : sequence of int
        One sampler seed per model (also of its chains' starting points).
    map_results : list of dict, optional
        One :func:`~beaminfer.infer.fit.fit_map` result per model; fitted here (one
        at a time) if not given.
    target_accept : float
        NUTS's target acceptance probability.
    batch_size : int, optional
        Fits per compiled program. None: all models in one batch. Otherwise the
        models run in batches of this many, the last one filled up with repeats of
        its last fit (their draws are dropped), so every batch uses one program.
    padding : {"bucket", "max", "exact"}
        How the fits' likelihood lengths are made equal within a batch
        (:func:`common_lengths`, and a correlated model's ring blocks,
        :func:`common_blocks`): "bucket" (default) keeps the number of distinct
        compiled programs small; "exact" refuses unequal lengths (as is done for
        every-circle series factors, which are not padded: one fit per program).
    program_cache : ProgramCache, optional
        Traced programs to reuse and keep (in memory, and on disk with a folder);
        None traces them for this call only.
    progress : bool
        Show a progress bar per batch.

    Returns
    -------
    list of tuple
        ``(NutsDraws, info)`` per model, in order. ``info`` holds what
        ``run_nuts``'s does (``timing``, ``engine`` = "scan-batched", ``map``,
        ``seed``, ``chains``, ``draws``, ``warmup``, ``n_likelihood_samples``: the
        padded count) and ``batch_size`` and ``batch_nuts_s`` (the wall time of its
        whole batch); ``timing["nuts_s_including_compile"]`` is that wall time
        divided by the fits of the batch.

    Raises
    ------
    BeamInferError
        Models of different structures, a seed or MAP count that does not match the
        models, a bad ``batch_size`` or ``padding``, unequal lengths with
        ``padding="exact"``, or a failed MAP fit.
    """
    from beaminfer.infer.fit import fit_map

    models = list(models)
    seeds = [int(s) for s in seeds]
    if padding not in PADDINGS:
        raise BeamInferError(f"padding must be one of {PADDINGS}, got {padding!r}")
    if len(seeds) != len(models):
        raise BeamInferError(f"{len(models)} models but {len(seeds)} seeds")
    if map_results is not None and len(map_results) != len(models):
        raise BeamInferError(f"{len(models)} models but {len(map_results)} MAP results")
    if batch_size is not None and batch_size < 1:
        raise BeamInferError(f"batch_size must be >= 1, got {batch_size}")
    use_jitted_programs(program_cache)
    check_structure(models)
    if map_results is None:
        map_results = [fit_map(m) for m in models]
    whitened = [m.whiten(f["_vec"], f["_cov"]) for m, f in zip(models, map_results, strict=True)]
    size = batch_size or len(models)
    if not all(paddable(w) for w in whitened):  # series factors: one fit per program, as is
        size, padding = 1, "exact"
    groups = [list(range(s, min(s + size, len(models)))) for s in range(0, len(models), size)]
    fills = [g + [g[-1]] * (size - len(g)) for g in groups]
    settings = (chains, draws, warmup, float(target_accept), size)
    names = [_program_name([whitened[i] for i in f], padding, settings) for f in fills]
    out = [None] * len(groups)
    # a program no worker has yet is compiled by one of them; the others run other fits
    for k in FirstUse.of(program_cache).order(names):
        out[k] = _run_group(
            [whitened[i] for i in fills[k]],
            [seeds[i] for i in fills[k]],
            [map_results[i] for i in fills[k]],
            len(groups[k]),
            chains,
            draws,
            warmup,
            target_accept,
            padding,
            program_cache,
            progress,
        )
    return [r for group in out for r in group]


def _program_name(whitened: list[BeamModel], padding: str, settings: tuple) -> str:
    """:func:`~beaminfer.infer.first_use.program_name` of the program a batch runs."""
    if padding == "exact" or not all(paddable(w) for w in whitened):
        key = structure(whitened[0])
    else:
        key = structure(
            pad_likelihood(
                whitened[0], common_lengths(whitened, padding), common_blocks(whitened, padding)
            )
        )
    return program_name(*key, *settings)


def _run_group(whitened, seeds, fits, n_real, chains, draws, warmup, accept, padding, cache, bar):
    """One batch: pad, stack, run; the first ``n_real`` fits' (NutsDraws, info)."""
    if padding == "exact" or not all(paddable(w) for w in whitened):
        check_structure(whitened, lengths=True)  # series factors are not padded
        lengths, padded = common_lengths(whitened, "exact"), whitened
    else:
        lengths = common_lengths(whitened, padding)
        blocks = common_blocks(whitened, padding)
        padded = [pad_likelihood(w, lengths, blocks) for w in whitened]
    z0 = np.stack(
        [_initial_params(w.n_params, chains, s) for w, s in zip(padded, seeds, strict=True)]
    )
    t0 = time.perf_counter()
    z, stats, timing = run_batched_chains(
        padded, chains, draws, warmup, seeds, z0, accept, bar, cache
    )
    wall = time.perf_counter() - t0
    n_lik = int(sum(lengths))
    out = []
    for i in range(n_real):
        per_fit = {k: v / len(padded) for k, v in timing.items()}
        info = {
            "n_likelihood_samples": n_lik,
            "timing": per_fit,
            "engine": "scan-batched",
            "map": fits[i],
            "seed": seeds[i],
            "chains": chains,
            "draws": draws,
            "warmup": warmup,
            "batch_size": len(padded),
            "batch_nuts_s": wall,
            "likelihood": padded[i].noise_likelihood_name(),
        }
        result = NutsDraws(z[i], {k: v[i] for k, v in stats.items()}, padded[i].whitening)
        result.timing = per_fit
        out.append((result, info))
    return out
