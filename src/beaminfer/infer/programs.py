"""NumPyro's NUTS kernel as two compiled programs, traced once per model structure.

``init(seed, z0, arrays, whitening)`` starts the chains (vectorized over the
first axis of ``z0``); ``chunk(state, arrays, whitening)`` advances them by a
fixed number of iterations in one ``lax.scan`` and returns the state and the
per-iteration draws and statistics. The state travels as a flat list of arrays,
so both programs take and give only lists, dicts and arrays. The data and the
whitening are arguments, not constants: transits of the same padded size share
the programs.

Tracing NUTS vectorized over chains costs seconds, more than sampling a transit.
So the caller may pass a :class:`ProgramCache`: it keeps the programs in memory
for as long as the caller holds it and, when it has a folder (the commands get
one from ``beaminfer.infer.products.enable_compile_cache``), serializes them with
:mod:`jax.export` to disk: a later process loads them instead of tracing, and
JAX's persistent compilation cache then skips the XLA compilation too. The on-disk
key covers the model structure, the sampler settings, the jax, jaxlib and numpyro
versions and a hash of the source of the modules that define the density, so a
changed model is retraced.

Batched programs (``batch=B`` in :func:`get_programs`, driven by
:func:`run_batched_chains`; :mod:`beaminfer.infer.batched` is the user-facing
entry point) are the same two programs vmapped over a leading axis of ``B`` fits:
the seeds, starting points, data arrays and whitening are stacked along it, so ``B``
fits of one model structure advance together in one compiled, vectorized program.
Each fit gets the key ``PRNGKey(seed)`` of its own seed, as one at a time.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from beaminfer.formats.files import atomic_path
from beaminfer.infer.models import BeamModel
from beaminfer.runtime import stage

#: statistics returned per iteration, in order (ArviZ names)
STAT_NAMES = ("diverging", "n_steps", "energy", "lp", "acceptance_rate", "step_size")
#: the modules whose source defines the traced density and kernel use
_SOURCES = (
    "models.py",
    "likelihood.py",
    "pointing.py",
    "physics.py",
    "params.py",
    "../beams/shapelets.py",
    "../beams/wings.py",
    "../beams/gaussian.py",
    "../beams/family.py",
    "noise_cov.py",
    "noise_crossings.py",
    "quasisep.py",
    "programs.py",
    "../constants.py",
)


@dataclass(frozen=True)
class Programs:
    """The compiled ``init`` and ``chunk`` programs and the chunk length."""

    init: object
    chunk: object
    chunk_length: int


class ProgramCache:
    """The traced NUTS programs of one caller: in memory and, with a folder, on disk.

    Parameters
    ----------
    folder : path-like, optional
        Where serialized programs are kept across processes (created on first
        use; safe to delete). None keeps them in memory only. The environment
        variable ``BEAMINFER_PROGRAM_CACHE=0`` switches the disk copy off.

    Notes
    -----
    Pass the same object to every :func:`~beaminfer.infer.sample.run_nuts` call that
    should share programs (a command's run, a validation worker's simulations).
    """

    def __init__(self, folder=None):
        self.folder = Path(folder) if folder is not None else None
        self.programs: dict[tuple, Programs] = {}

    def __repr__(self) -> str:
        return f"ProgramCache(folder={self.folder!r}, {len(self.programs)} in memory)"

    def disk_base(self, key: tuple) -> Path | None:
        """Path stem of the serialized programs of ``key``; None: no disk copy."""
        if self.folder is None or os.environ.get("BEAMINFER_PROGRAM_CACHE", "1") == "0":
            return None
        digest = _disk_key(key)
        return self.folder / f"nuts-{digest}" if digest else None


def chunk_length(warmup: int, draws: int, max_chunks: int = 20) -> int:
    """Iterations per chunk: at most ``max_chunks`` chunks, and if possible a divisor of
    both ``warmup`` and ``draws`` (so that warmup and sampling can be timed apart)."""
    n_iter = warmup + draws
    g = math.gcd(warmup, draws)
    aligned = [d for d in range(1, g + 1) if g % d == 0 and n_iter // d <= max_chunks]
    if aligned:
        return aligned[0]
    return n_iter // max(k for k in range(1, max_chunks + 1) if n_iter % k == 0)


def structure(model: BeamModel) -> tuple:
    """What the traced programs depend on besides their array arguments.

    The rings per transit count only with the pointing model (its offsets are per
    ring); without it, the number of transits stands in their place.
    """
    rings = tuple(t.n_rings for t in model.transits) if model.pointing else model.n_transits
    return (
        model.kind,
        model.pointing,
        model.smearing,
        model.smear_nodes_n,
        model.x_star_nominal,
        model.y_star_nominal,
        model.n_params,
        rings,
        tuple(tuple(a["obs"].shape) for a in model.likelihood_arrays),
        *model.noise_key(),  # () for white noise: its keys are unchanged
    )


def program_args(model: BeamModel):
    """(arrays, whitening) as the programs take them: every leaf an array (the noise
    sigma, a Python float in the model, too), so that the exported signature is fixed."""
    arrays = [{k: jnp.asarray(v) for k, v in a.items()} for a in model.likelihood_arrays]
    return arrays, tuple(jnp.asarray(w) for w in model.whitening)


def _kernel(model: BeamModel, warmup: int, target_accept: float):
    """(init over chains, sample_kernel) of NumPyro's NUTS on the model's potential."""
    from numpyro.infer.hmc import hmc
    from numpyro.infer.util import potential_energy

    def potential_fn_gen(arrays, whitening):
        return lambda z: potential_energy(model, (arrays, whitening), {}, {"z": z})

    init_kernel, sample_kernel = hmc(potential_fn_gen=potential_fn_gen, algo="NUTS")

    def init(seed, z0, arrays, whitening):
        keys = jax.random.split(jax.random.PRNGKey(seed), z0.shape[0])
        return jax.vmap(
            lambda z, k: init_kernel(
                z,
                num_warmup=warmup,
                target_accept_prob=target_accept,
                model_args=(arrays, whitening),
                rng_key=k,
            )
        )(z0, keys)

    return init, sample_kernel


def _over_chains(kernel):
    """``kernel`` applied to each chain of a state: vectorized on a GPU, in turn on a CPU.

    A vectorized NUTS step builds every chain's tree in lockstep, so each step costs the
    deepest tree of any chain (7-22 % more leapfrog steps for two chains of the paper's
    transits); a CPU core gains nothing from the vector width it buys, so there the
    chains take their steps one after the other (``lax.map``), each to its own depth
    (paper Jupiter I SBC: 0.75 instead of 1.21 CPU s per simulation). Each chain keeps its
    own key and adaptation; the draws differ from the vectorized program's only by the
    order of floating-point operations, which the trajectories amplify (4 x (500 + 1000)
    on paper Jupiter I: posterior means within 0.02 sd, sd within 2.6 %, MC error).
    """
    if jax.default_backend() != "cpu":
        return jax.vmap(kernel)
    return lambda state: jax.lax.map(kernel, state)


def _trace(
    model: BeamModel,
    chains: int,
    length: int,
    warmup: int,
    target_accept: float,
    batch: int | None = None,
):
    """The jitted (init, chunk) programs; with ``batch``, vmapped over a leading fit axis."""

    def init_program(seed, z0, arrays, whitening):
        init, _ = _kernel(model, warmup, target_accept)
        return jax.tree.leaves(init(seed, z0, arrays, whitening))

    def chunk_program(leaves, z0, arrays, whitening):
        init, sample_kernel = _kernel(model, warmup, target_accept)
        # tracing init (abstractly) sets the kernel's warmup settings and gives the state layout
        seed = jax.ShapeDtypeStruct((), jnp.uint32)
        treedef = jax.tree.structure(jax.eval_shape(init, seed, z0, arrays, whitening))
        state = jax.tree.unflatten(treedef, leaves)
        step = _over_chains(lambda s: sample_kernel(s, model_args=(arrays, whitening)))

        def body(state, _):
            state = step(state)
            return state, (
                state.z,
                state.diverging,
                state.num_steps,
                state.energy,
                -state.potential_energy,
                state.accept_prob,
                state.adapt_state.step_size,
            )

        state, out = jax.lax.scan(body, state, None, length=length)
        return jax.tree.leaves(state), out

    if batch is not None:  # every argument and result gains a leading axis of fits
        init_program, chunk_program = jax.vmap(init_program), jax.vmap(chunk_program)
    return jax.jit(init_program), jax.jit(chunk_program)


def _disk_key(key: tuple) -> str | None:
    """Hash of what a serialized program depends on; None if the sources cannot be read."""
    import jaxlib
    import numpyro

    here = Path(__file__).parent
    h = hashlib.sha256()
    h.update(repr((key, jax.__version__, jaxlib.__version__, numpyro.__version__)).encode())
    h.update(repr((jax.config.jax_enable_x64, jax.default_backend())).encode())
    try:
        for name in _SOURCES:
            h.update((here / name).read_bytes())
    except OSError:  # installed without sources: no disk copy, as it could not be invalidated
        return None
    return h.hexdigest()[:24]


def _load(path: Path):
    """The exported program in ``path`` (a :class:`jax.export.Exported`), None if unreadable."""
    from jax import export

    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # noqa: BLE001 - a stale or damaged cache entry is retraced
        return None


def _avals(leaves) -> list[tuple]:
    """(shape, dtype) of each leaf (arrays, scalars or abstract values)."""
    out = []
    for x in leaves:
        dtype = x.dtype if hasattr(x, "dtype") else np.asarray(x).dtype
        out.append((tuple(np.shape(x)), np.dtype(dtype)))
    return out


def _fits(init, chunk, args, length: int, batch: int | None = None) -> bool:
    """Whether loaded ``init`` and ``chunk`` programs take and give what this model needs.

    A cache entry is trusted only when the init program takes exactly the
    arguments' structure, shapes and dtypes, the chunk program takes the init's
    state and the same data and gives the state back with (length, chains, n) draws
    ((batch, length, chains, n) for batched programs).
    A well-formed program of another model under this key fails the test and is
    retraced.
    """
    seed, z0, arrays, whitening = args
    rest = (z0, arrays, whitening)
    shape = np.shape(z0)
    draws_shape = (length, *shape) if batch is None else (shape[0], length, *shape[1:])
    try:
        state = _avals(init.out_avals)
        n_state = len(state)
        return bool(
            init.in_tree == jax.tree.structure((args, {}))
            and _avals(init.in_avals) == _avals(jax.tree.leaves(args))
            and chunk.in_tree == jax.tree.structure((([0] * n_state, *rest), {}))
            and _avals(chunk.in_avals) == state + _avals(jax.tree.leaves(rest))
            and _avals(chunk.out_avals)[:n_state] == state
            and _avals(chunk.out_avals)[n_state][0] == draws_shape
        )
    except (AttributeError, IndexError, TypeError, ValueError):
        return False


def _save(path: Path, fn, *args):
    """Export ``fn`` for ``args`` to ``path``; return the exported program's call (the
    program later processes load, so its compilation is the one JAX's cache keeps), or
    None if it cannot be saved."""
    from jax import export

    try:
        blob = export.export(fn)(*args).serialize()
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path, force=True) as tmp:
            Path(tmp).write_bytes(blob)
    except (OSError, ImportError):  # read-only cache, or no flatbuffers: memory only
        return None
    except NotImplementedError:  # a host callback (the every-circle celerite likelihood)
        return None
    return export.deserialize(blob).call


def get_programs(
    model: BeamModel,
    chains: int,
    draws: int,
    warmup: int,
    target_accept: float,
    args,
    cache: ProgramCache | None = None,
    batch: int | None = None,
) -> Programs:
    """The programs for this model structure and these settings (memory, disk, or traced).

    Parameters
    ----------
    model : BeamModel
        A whitened model (:meth:`~beaminfer.infer.models.BeamModel.whiten`).
    chains, draws, warmup : int
        Sampler settings.
    target_accept : float
        NUTS's target acceptance probability.
    args : tuple
        ``(seed, z0, arrays, whitening)``, the ``init`` program's arguments (with
        ``batch``: each stacked along a leading axis of ``batch`` fits).
    cache : ProgramCache, optional
        Where traced programs are looked up and kept; None traces them for this call.
    batch : int, optional
        Fits advanced together (programs vmapped over a leading axis); None: one fit.

    Returns
    -------
    Programs
        The ``init`` and ``chunk`` programs and the chunk length.
    """
    cache = ProgramCache() if cache is None else cache
    length = chunk_length(warmup, draws)
    key = (structure(model), chains, length, warmup, float(target_accept))
    if batch is not None:
        key = (*key, ("batch", int(batch)))
    if key in cache.programs:
        return cache.programs[key]
    seed, z0, arrays, whitening = args
    base = cache.disk_base(key)
    init = chunk = None
    if base is not None:
        init, chunk = _load(base.with_suffix(".init")), _load(base.with_suffix(".chunk"))
        if init is not None and chunk is not None and _fits(init, chunk, args, length, batch):
            init, chunk = init.call, chunk.call
        else:  # missing, damaged or another model's programs: retraced and overwritten
            init = chunk = None
    if init is None or chunk is None:
        traced = (model, chains, length, warmup, target_accept)
        init, chunk = _trace(*traced) if batch is None else _trace(*traced, int(batch))
        if base is not None:
            leaves = jax.eval_shape(init, *args)
            init = _save(base.with_suffix(".init"), init, *args) or init
            chunk = _save(base.with_suffix(".chunk"), chunk, leaves, z0, arrays, whitening) or chunk
    cache.programs[key] = Programs(init, chunk, length)
    return cache.programs[key]


def _drive(progs: Programs, args, n_iter: int, warmup: int, desc: str, progress: bool, t0):
    """Run ``init`` then the chunks; (per-chunk outputs on the host, timing since ``t0``)."""
    seed, z0, arrays, whitening = args
    length = progs.chunk_length
    timing = {}
    bar = None
    if progress:
        bar = tqdm(total=n_iter, desc=f"{desc}: warmup", unit="it")
    try:
        leaves = progs.init(*args)
        outs = []
        for k in range(n_iter // length):
            if k * length == warmup and warmup % length == 0:
                jax.block_until_ready(leaves)
                timing["warmup_s_including_compile"] = time.perf_counter() - t0
            leaves, out = progs.chunk(leaves, z0, arrays, whitening)
            outs.append(out)
            if bar is not None:
                if (k + 1) * length >= warmup:
                    bar.set_description(f"{desc}: sampling", refresh=False)
                bar.update(length)
        outs = jax.device_get(outs)
    finally:
        if bar is not None:
            bar.close()
    return outs, timing


def _finish_timing(timing: dict, t0: float) -> dict:
    timing["nuts_s_including_compile"] = time.perf_counter() - t0
    if "warmup_s_including_compile" in timing:
        timing["sampling_s"] = (
            timing["nuts_s_including_compile"] - timing["warmup_s_including_compile"]
        )
    return timing


def run_chains(model, chains, draws, warmup, seed, z0, target_accept, progress, cache=None):
    """Run NUTS: (z (chain, draw, n), stats of (chain, draw) arrays, timing), warmup dropped.

    Parameters
    ----------
    model : BeamModel
        A whitened model.
    chains, draws, warmup, seed : int
        Sampler settings.
    z0 : array_like
        (chains, n) starting points in the whitened coordinates.
    target_accept : float
        NUTS's target acceptance probability.
    progress : bool
        Show a progress bar.
    cache : ProgramCache, optional
        Traced programs to reuse and keep (see :func:`get_programs`).

    Returns
    -------
    tuple
        ``(z, stats, timing)``. The timing holds ``nuts_s_including_compile`` and,
        when a chunk boundary falls at the end of warmup, ``warmup_s_including_compile``
        and ``sampling_s``.
    """
    t0 = time.perf_counter()
    arrays, whitening = program_args(model)
    args = (np.uint32(seed), jnp.asarray(z0), arrays, whitening)
    stage("nuts-trace")
    progs = get_programs(model, chains, draws, warmup, target_accept, args, cache)
    stage("nuts-run")
    desc = f"NUTS, {chains} chains"
    outs, timing = _drive(progs, args, warmup + draws, warmup, desc, progress, t0)
    z, *stats = (np.swapaxes(np.concatenate([o[i] for o in outs])[warmup:], 0, 1) for i in range(7))
    return z, dict(zip(STAT_NAMES, stats, strict=True)), _finish_timing(timing, t0)


def stack_args(models: list[BeamModel], seeds, z0) -> tuple:
    """The batched programs' ``(seeds, z0, arrays, whitening)``: each fit's along axis 0.

    Parameters
    ----------
    models : list of BeamModel
        Whitened models of one :func:`structure`.
    seeds : sequence of int
        One sampler seed per model.
    z0 : array_like
        (fits, chains, n) starting points.

    Returns
    -------
    tuple
        The stacked arguments.
    """
    per_fit = [program_args(m) for m in models]
    arrays = jax.tree.map(lambda *xs: jnp.stack(xs), *[a for a, _ in per_fit])
    whitening = jax.tree.map(lambda *xs: jnp.stack(xs), *[w for _, w in per_fit])
    seeds = np.asarray([np.uint32(s) for s in seeds], dtype=np.uint32)
    return jnp.asarray(seeds), jnp.asarray(z0), arrays, whitening


def run_batched_chains(
    models, chains, draws, warmup, seeds, z0, target_accept, progress, cache=None
):
    """Run NUTS on several fits of one model structure together, in one vectorized program.

    Parameters
    ----------
    models : list of BeamModel
        Whitened models sharing :func:`structure` (not checked here; see
        :func:`beaminfer.infer.batched.run_nuts_batched`).
    chains, draws, warmup : int
        Sampler settings, the same for every fit.
    seeds : sequence of int
        One seed per fit (its chains' keys are those :func:`run_chains` gives it).
    z0 : array_like
        (fits, chains, n) starting points in the whitened coordinates.
    target_accept : float
        NUTS's target acceptance probability.
    progress : bool
        Show a progress bar.
    cache : ProgramCache, optional
        Traced programs to reuse and keep (keyed also by the number of fits).

    Returns
    -------
    tuple
        ``(z, stats, timing)``: z (fit, chain, draw, n), stats (fit, chain, draw)
        arrays, the timing of the whole batch (as :func:`run_chains`'s).
    """
    t0 = time.perf_counter()
    batch = len(models)
    args = stack_args(models, seeds, z0)
    progs = get_programs(models[0], chains, draws, warmup, target_accept, args, cache, batch)
    desc = f"NUTS, {batch} fits x {chains} chains"
    outs, timing = _drive(progs, args, warmup + draws, warmup, desc, progress, t0)
    z, *stats = (
        np.swapaxes(np.concatenate([o[i] for o in outs], axis=1)[:, warmup:], 1, 2)
        for i in range(7)
    )
    return z, dict(zip(STAT_NAMES, stats, strict=True)), _finish_timing(timing, t0)
