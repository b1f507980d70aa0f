"""The campaign's posterior engine: the one place that runs NUTS for a batch of detectors.

:func:`sample_batch` takes the beam models of several detectors (each with its MAP fit)
and returns one set of NUTS draws per model. Models that share a compiled program's
structure and padded lengths go through the batched sampler
(:func:`beaminfer.infer.batched.run_nuts_batched`), all in one vectorized program on a
GPU and one per program on a CPU (:func:`~beaminfer.infer.batched.default_batch_size`);
a correlated-noise model's ring blocks are padded to a bucket there too, so that detectors
of similar size share one compiled program; an every-circle (series) correlated model
alone through :func:`beaminfer.infer.sample.run_nuts`. :func:`fit_batch` fits the MAP of
models of one structure in one vectorized program (a correlated one: one fit per program
on a CPU, padded to its bucket, so that the program serves every detector of the bucket).
Nothing else in the campaign knows which."""

from __future__ import annotations

from dataclasses import dataclass

from beaminfer.errors import BeamInferError


@dataclass(frozen=True)
class NutsSettings:
    """Chains, draws per chain, warmup iterations per chain of every detector's NUTS run."""

    chains: int = 4
    draws: int = 1000
    warmup: int = 300

    def to_dict(self) -> dict:
        """JSON-able settings (part of the campaign's input hash)."""
        return {"chains": self.chains, "draws": self.draws, "warmup": self.warmup}


def _group_key(model) -> tuple:
    """The traced program's structure apart from what a batch pads (the likelihood lengths
    and a correlated model's ring-block shapes)."""
    from beaminfer.infer.batched import batch_key

    return batch_key(model)


def _length_key(model) -> tuple:
    """The padded lengths (:func:`~beaminfer.infer.batched.bucket_length`) of each transit,
    and its ring-block bucket (:func:`~beaminfer.infer.batched.common_blocks`).

    NUTS fits sampled together advance in lockstep and are padded to the longest; on a
    CPU fits of different lengths cost more together than apart (docs/campaign.md), so a
    batch holds fits of one bucket only.
    """
    from beaminfer.infer.batched import common_blocks, common_lengths

    return tuple(common_lengths([model])), tuple(common_blocks([model]))


def fit_batch(models, program_cache=None) -> list:
    """MAP fits of each model: one vectorized program per structure where the installation
    has :func:`beaminfer.infer.batched_fit.fit_map_batched`, else one at a time.

    Parameters
    ----------
    models : sequence of BeamModel
        The detectors' models.
    program_cache : ProgramCache, optional
        The worker's compiled programs.

    Returns
    -------
    list
        One :func:`~beaminfer.infer.fit.fit_map` record per model, or the
        :class:`~beaminfer.errors.BeamInferError` of a failed fit in its place.
    """
    from beaminfer.infer.batched import default_batch_size, paddable
    from beaminfer.infer.batched_fit import fit_map_batched
    from beaminfer.infer.fit import fit_map

    groups: dict[tuple, list[int]] = {}
    for i, m in enumerate(models):
        groups.setdefault(_group_key(m), []).append(i)
    out: list = [None] * len(models)
    for members in groups.values():
        group = [models[i] for i in members]
        white = all(m.noise == "white" for m in group)
        if all(paddable(m) for m in group) and (len(members) > 1 or not white):
            # white: the group in one program; correlated ring blocks: the device's batch
            # (one fit per program on a CPU), each padded to its bucket's program
            size = None if white else default_batch_size(len(members))
            res = fit_map_batched(
                group, program_cache=program_cache, errors="return", batch_size=size
            )
        else:
            res = []
            for m in group:
                try:
                    res.append(fit_map(m))
                except BeamInferError as exc:
                    res.append(exc)
        for i, r in zip(members, res, strict=True):
            out[i] = r
    return out


def sample_batch(models, fits, seeds, settings: NutsSettings, program_cache=None) -> list:
    """NUTS draws of each model, started from its MAP fit.

    Models of one structure (:func:`beaminfer.infer.programs.structure` apart from the
    likelihood lengths) and of one padded length per transit (:func:`_length_key`) go
    together through :func:`beaminfer.infer.batched.run_nuts_batched` (same posterior as
    one at a time), in programs of
    :func:`~beaminfer.infer.batched.default_batch_size` fits: all of them on a GPU, one on
    a CPU, where NUTS's lockstep trees make a batch cost more than the dispatch it saves
    (6 LFI 70 GHz radiometers: 20.6 s of CPU in one program, 10.2 s one per program,
    docs/campaign.md). A white-noise model, or a correlated one's ring blocks, is padded
    to its bucket either way, so that detectors of similar size share compiled programs.
    An every-circle correlated model (series factors, not padded) alone in its structure
    runs through :func:`~beaminfer.infer.sample.run_nuts`.

    Parameters
    ----------
    models : sequence of BeamModel
        The detectors' models.
    fits : sequence of dict
        Their :func:`~beaminfer.infer.fit.fit_map` results.
    seeds : sequence of int
        One sampler seed per model.
    settings : NutsSettings
        The NUTS settings.
    program_cache : ProgramCache, optional
        The worker's traced programs.

    Returns
    -------
    list of tuple
        ``(NutsDraws, info)`` per model, as :func:`~beaminfer.infer.sample.run_nuts`.
    """
    from beaminfer.infer.batched import default_batch_size, paddable, run_nuts_batched
    from beaminfer.infer.sample import run_nuts

    nuts = {"chains": settings.chains, "draws": settings.draws, "warmup": settings.warmup}
    groups: dict[tuple, list[int]] = {}
    for i, m in enumerate(models):
        groups.setdefault((_group_key(m), _length_key(m)), []).append(i)
    out: list = [None] * len(models)
    for members in groups.values():
        if len(members) > 1 or all(paddable(models[i]) for i in members):
            res = run_nuts_batched(
                [models[i] for i in members],
                seeds=[int(seeds[i]) for i in members],
                map_results=[fits[i] for i in members],
                program_cache=program_cache,
                batch_size=default_batch_size(len(members)),
                **nuts,
            )
            for i, r in zip(members, res, strict=True):
                out[i] = r
            continue
        for i in members:
            out[i] = run_nuts(
                models[i],
                seed=int(seeds[i]),
                progress=False,
                map_result=fits[i],
                program_cache=program_cache,
                **nuts,
            )
    return out
