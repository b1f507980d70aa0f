"""The one record of a MAP fit, built the same way by the single and the batched fits.

:func:`fit_record` takes what a solver found (the natural-parameter vector, its
Gauss-Newton covariance, chi2 on whitened residuals, the effective number of
parameters and the reported parameters with their delta-method errors), runs the fit's
checks (:mod:`beaminfer.infer.checks`: raise under ``strict``, else warn and record)
and returns a typed :class:`FitRecord`. The record also reads as a mapping with the keys
``fit_<stem>.json`` has always had (``record["chi2_dof"]``), the arrays under ``_cov`` and
``_vec``; :func:`beaminfer.formats.products.write_fit` writes it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from beaminfer.formats.provenance import version_record
from beaminfer.infer.checks import (
    PatchTooSmallError,
    UnconstrainedError,
    chi2_check,
    contraction,
    patch_check,
    unconstrained_message,
    warn,
)

#: The record's keys before the engine and the checks, in fit_<stem>.json's order.
_HEAD = (
    "model",
    "pointing",
    "smearing",
    "noise",
    "noise_line",
    "files",
    "events",
    "n_data",
    "n_params",
    "p_eff",
    "dof",
    "chi2",
    "chi2_dof",
    "params",
    "natural",
    "covariance",
    "converged",
    "n_evaluations",
    "wall_time_s",
)
#: The checks' keys (:func:`fit_checks`).
_CHECKS = (
    "contraction",
    "constrained",
    "chi2_band",
    "chi2_outside_band",
    "patch",
    "warnings",
)


@dataclass(frozen=True)
class FitRecord(Mapping):
    """A MAP fit: the model, the data, the solution, its errors and its checks.

    Attributes
    ----------
    stamp : dict
        Package version and provenance (:func:`~beaminfer.formats.provenance.version_record`).
    model : str
        The beam model kind.
    pointing, smearing : bool
        Whether the pointing offsets and the smearing were fitted.
    noise : dict
        The noise model's record; ``noise_line`` its one-line description.
    noise_line : str
        See ``noise``.
    files, events : list of str
        The transits' TOD files and events.
    n_data, n_params : int
        Samples and free parameters.
    p_eff : float
        Effective number of parameters tr(F_data C_post).
    dof : float
        n_data - p_eff.
    chi2, chi2_dof : float
        chi2 of the whitened residuals, and per DOF.
    params : dict
        Reported name -> ``{"value", "error"}``.
    natural : dict
        ``names`` and ``vector`` of the natural parameters.
    covariance : list or None
        The covariance as nested lists (None above 64 parameters).
    converged : bool
        The solver's verdict.
    n_evaluations : int
        Objective evaluations (iterations of the batched solver).
    wall_time_s : float
        Seconds the fit took (a batched fit's share of its batch).
    contraction, constrained, chi2_band, chi2_outside_band, patch, warnings
        The checks (:func:`fit_checks`).
    map_engine : str or None
        ``"lm-batched"`` for the batched solver, None for SciPy's.
    cov, vec : numpy.ndarray
        The covariance and the natural-parameter vector (``_cov``, ``_vec``; not written).
    """

    stamp: dict
    model: str
    pointing: bool
    smearing: bool
    noise: dict
    noise_line: str
    files: list
    events: list
    n_data: int
    n_params: int
    p_eff: float
    dof: float
    chi2: float
    chi2_dof: float
    params: dict
    natural: dict
    covariance: list | None
    converged: bool
    n_evaluations: int
    wall_time_s: float
    contraction: dict
    constrained: bool
    chi2_band: list
    chi2_outside_band: bool
    patch: dict | None
    warnings: list
    map_engine: str | None = None
    #: the MAP fit's likelihood in words (the single fit names it; None: not recorded)
    map_likelihood: str | None = None
    cov: np.ndarray = field(default=None, repr=False)
    vec: np.ndarray = field(default=None, repr=False)

    def _keys(self) -> tuple:
        engine = ("map_engine",) if self.map_engine is not None else ()
        lik = ("map_likelihood",) if self.map_likelihood is not None else ()
        return (*self.stamp, *_HEAD, *engine, *lik, *_CHECKS, "_cov", "_vec")

    def __getitem__(self, key: str):
        """The value under fit_<stem>.json's key (``_cov``/``_vec``: the arrays)."""
        if key in self.stamp:
            return self.stamp[key]
        if key in ("_cov", "_vec"):
            return getattr(self, key[1:])
        if key in _HEAD or key in _CHECKS or (key == "map_engine" and self.map_engine):
            return getattr(self, key)
        if key == "map_likelihood" and self.map_likelihood is not None:
            return self.map_likelihood
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        """The keys in fit_<stem>.json's order."""
        return iter(self._keys())

    def __len__(self) -> int:
        """Number of keys."""
        return len(self._keys())


def fit_checks(model, params: dict, cov, chi2_dof: float, dof: float, strict: bool) -> dict:
    """The fit's checks (:mod:`beaminfer.infer.checks`): raise, or warn, and record.

    Parameters
    ----------
    model : BeamModel
        The model fitted (its layout, prior and transits).
    params : dict
        The reported parameters.
    cov : numpy.ndarray
        The natural parameters' covariance.
    chi2_dof, dof : float
        chi2 per DOF and the DOF.
    strict : bool
        Raise an unconstrained parameter or a too-small patch (else warn and record).

    Returns
    -------
    dict
        ``contraction``, ``constrained``, ``chi2_band``, ``chi2_outside_band``, ``patch``,
        ``warnings``.

    Raises
    ------
    UnconstrainedError, PatchTooSmallError
        Under ``strict``.
    """
    _, sd = model.prior_vectors()
    contr = contraction(model.layout(), np.diag(cov), sd)
    patches = [patch_check(params, t.attrs) for t in model.transits]
    patches = [p for p in patches if p is not None]
    patch = min(patches, key=lambda p: p["patch_half_width_deg"]) if patches else None
    chi2 = chi2_check(chi2_dof, dof)
    messages = []
    for error, message in (
        (UnconstrainedError, unconstrained_message(contr, "MAP fit")),
        (PatchTooSmallError, patch["message"] if patch and patch["too_small"] else None),
    ):
        if message is None:
            continue
        if strict:
            raise error(message)
        messages.append(message)
    messages += [chi2["message"]] if chi2["outside"] else []
    for message in messages:
        warn(message)
    return {
        "contraction": contr,
        "constrained": unconstrained_message(contr, "MAP fit") is None,
        "chi2_band": chi2["band"],
        "chi2_outside_band": chi2["outside"],
        "patch": patch,
        "warnings": messages,
    }


def fit_record(
    model,
    *,
    vec,
    cov,
    chi2: float,
    p_eff: float,
    params: dict,
    converged: bool,
    n_evaluations: int,
    wall_time_s: float,
    strict: bool,
    stamp: dict | None = None,
    engine: str | None = None,
    likelihood: str | None = None,
) -> FitRecord:
    """The record of a MAP fit from what its solver found (checks run here).

    Parameters
    ----------
    model : BeamModel
        The model fitted.
    vec, cov : numpy.ndarray
        The natural-parameter vector and its covariance.
    chi2 : float
        chi2 of the whitened data residuals.
    p_eff : float
        Effective number of parameters.
    params : dict
        The reported parameters (delta-method errors).
    converged : bool
        The solver's verdict.
    n_evaluations : int
        Objective evaluations (or iterations).
    wall_time_s : float
        Seconds the fit took.
    strict : bool
        See :func:`fit_checks`.
    stamp : dict, optional
        The version record (default: made now; a batch shares one).
    engine : str, optional
        ``map_engine`` (the batched solver's name).
    likelihood : str, optional
        ``map_likelihood`` (the likelihood the MAP was found on, in words).

    Returns
    -------
    FitRecord
        The record.

    Raises
    ------
    UnconstrainedError, PatchTooSmallError
        Under ``strict`` (:func:`fit_checks`).
    """
    vec, cov = np.asarray(vec, dtype=float), np.asarray(cov, dtype=float)
    dof = model.n_data - p_eff
    checks = fit_checks(model, params, cov, chi2 / dof, dof, strict)
    return FitRecord(
        stamp=version_record() if stamp is None else stamp,
        model=model.kind,
        pointing=model.pointing,
        smearing=model.smearing,
        noise=model.noise_record(),
        noise_line=model.noise_line(),
        files=[t.path for t in model.transits],
        events=[t.event for t in model.transits],
        n_data=model.n_data,
        n_params=model.n_params,
        p_eff=p_eff,
        dof=dof,
        chi2=chi2,
        chi2_dof=chi2 / dof,
        params=params,
        natural={"names": [n for n, _ in model.layout()], "vector": vec.tolist()},
        covariance=cov.tolist() if model.n_params <= 64 else None,
        converged=bool(converged),
        n_evaluations=int(n_evaluations),
        wall_time_s=wall_time_s,
        map_engine=engine,
        map_likelihood=likelihood,
        cov=cov,
        vec=vec,
        **checks,
    )
