"""Posteriors for the comparison: their model names, sizes and per-ring log-likelihood."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.posterior import read_posterior
from beaminfer.infer.params import BEAM_NAMES

#: The pointwise variable of :func:`pointwise` (every transit's rings, concatenated).
POINTWISE_VAR = "rings"


def model_name(idata, path=None) -> str:
    """The model's product name: ``<model>[_pointing][_smearing]`` from the posterior.

    Parameters
    ----------
    idata : arviz.InferenceData
        A posterior of ``beaminfer sample``.
    path : path-like, optional
        Its file: ``posterior_<name>.nc`` gives the name when the attributes lack it.

    Returns
    -------
    str
        The name.
    """
    attrs = idata.posterior.attrs
    if "model" in attrs:
        name = str(attrs["model"])
        name += "_pointing" if int(attrs.get("pointing", 0)) else ""
        name += "_smearing" if int(attrs.get("smearing", 0)) else ""
        return name
    if path is not None:
        return Path(path).stem.removeprefix("posterior_")
    raise BeamInferError("posterior without a model attribute: give its file")


def complexity(idata) -> int:
    """The number of natural beam parameters of the posterior's model (for ties).

    Parameters
    ----------
    idata : arviz.InferenceData
        A posterior of ``beaminfer sample``.

    Returns
    -------
    int
        ``len(BEAM_NAMES[model])`` plus the pointing offsets' count; the number of
        posterior variables when the model is not known.
    """
    post = idata.posterior
    kind = str(post.attrs.get("model", ""))
    n = len(BEAM_NAMES[kind]) if kind in BEAM_NAMES else len(post.data_vars)
    for name in post.data_vars:
        if str(name).startswith("offset_"):
            n += int(np.prod(post[name].shape[2:]))
    return n


def pointwise(idata) -> np.ndarray:
    """The per-ring log-likelihood of every transit, as one (chain, draw, ring) array.

    Parameters
    ----------
    idata : arviz.InferenceData
        A posterior with a ``log_likelihood`` group of ``obs_<i>`` (chain, draw,
        ring_<i>) variables, one per transit.

    Returns
    -------
    numpy.ndarray
        (chain, draw, ring): the transits' rings one after the other.

    Raises
    ------
    BeamInferError
        No log_likelihood group, or one without per-ring variables.
    """
    if "log_likelihood" not in idata.groups():
        raise BeamInferError("posterior has no log_likelihood group: sample it again")
    ll = idata.log_likelihood
    names = sorted((str(v) for v in ll.data_vars if str(v).startswith("obs_")), key=_index)
    if not names:
        raise BeamInferError("posterior's log_likelihood has no per-ring obs_<i> variable")
    parts = [np.asarray(ll[n].values).reshape(*ll[n].shape[:2], -1) for n in names]
    return np.concatenate(parts, axis=-1)


def loo_data(rings: np.ndarray):
    """An InferenceData with just the pointwise log-likelihood, for :func:`arviz.loo`.

    Parameters
    ----------
    rings : numpy.ndarray
        (chain, draw, ring) log-likelihood.

    Returns
    -------
    arviz.InferenceData
        log_likelihood ``rings`` (and a placeholder posterior).
    """
    import arviz as az

    return az.from_dict(
        posterior={"_": np.zeros(rings.shape[:2])},
        log_likelihood={POINTWISE_VAR: rings},
        dims={POINTWISE_VAR: ["ring"]},
    )


def _index(name: str) -> int:
    tail = name.removeprefix("obs_")
    return int(tail) if tail.isdigit() else 0


def read_posteriors(paths) -> list[tuple[str, object, Path]]:
    """(name, InferenceData, path) of each posterior file, names made distinct.

    Parameters
    ----------
    paths : sequence of path-like
        ``posterior_<model>.nc`` files (at least two).

    Returns
    -------
    list of tuple
        In the given order; a repeated name gets ``@<parent folder>`` (and then
        ``#<position>``) appended.
    """
    if len(paths) < 2:
        raise BeamInferError("compare needs at least two posteriors")
    out, seen = [], set()
    for k, p in enumerate(paths):
        p = Path(p)
        idata = read_posterior(p)
        name = model_name(idata, p)
        if name in seen:
            name = f"{name}@{p.parent.name}"
        if name in seen:
            name = f"{name}#{k}"
        seen.add(name)
        out.append((name, idata, p))
    return out
