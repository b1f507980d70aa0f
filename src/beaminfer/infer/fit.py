"""MAP fits: regularised least squares (Gaussian priors as extra residuals), with
Gauss-Newton Hessian errors, chi2/DOF and DOF, as in the paper's Table 2.

The data residuals are those of the model's noise model
(:meth:`~beaminfer.infer.models.BeamModel.data_residuals`): (obs - model)/sigma for white
noise, the whitened residuals L^-1 (obs - model) for correlated noise, so that least
squares is the generalised (GLS) MAP and chi2 = r^T C^-1 r is on whitened residuals."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from beaminfer.errors import BeamInferError
from beaminfer.infer import noise_crossings
from beaminfer.infer.models import BeamModel
from beaminfer.infer.params import REPORTED, natural, reported
from beaminfer.infer.record import FitRecord, fit_record

#: the MAP fit's likelihood choices (:func:`fit_map`)
MAP_LIKELIHOODS = ("auto", "exact")


def reported_vector_fn(model: BeamModel):
    """Vector -> dict of reported parameters (r_k_mk has one entry per transit).

    Parameters
    ----------
    model : BeamModel
        The model whose :meth:`~BeamModel.unpack` and nominal centre are used.

    Returns
    -------
    callable
        ``vec -> dict``, differentiable (JAX), :func:`~beaminfer.infer.params.reported`.
    """

    def fn(vec):
        return reported(model.unpack(vec), model.x_star_nominal, model.y_star_nominal, jnp)

    return fn


def propagate(model: BeamModel, vec, cov) -> dict:
    """Values and 1-sigma errors of the reported parameters by the delta method."""
    fn = reported_vector_fn(model)
    vals = fn(jnp.asarray(vec))
    jac = jax.jacfwd(fn)(jnp.asarray(vec))
    return delta_method(vals, jac, cov)


def delta_method(vals: dict, jac: dict, cov) -> dict:
    """Reported values and errors sqrt(diag(J C J^T)) from their values and Jacobians.

    Parameters
    ----------
    vals, jac : dict
        Reported name -> value (scalar or per transit) and its Jacobian in the vector.
    cov : array, shape (n, n)
        Covariance of the vector.

    Returns
    -------
    dict
        Name -> ``{"value", "error"}`` (lists for ``r_k_mk``).
    """
    out = {}
    for name in REPORTED:
        if name not in vals:
            continue
        v = np.atleast_1d(np.asarray(vals[name]))
        j = np.atleast_2d(np.asarray(jac[name]))
        err = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", j, cov, j), 0.0))
        if name == "r_k_mk":
            out[name] = {"value": v.tolist(), "error": err.tolist()}
        else:
            out[name] = {"value": float(v[0]), "error": float(err[0])}
    return out


def _solve(residuals, jac, x0, n_params: int, max_nfev: int):
    """scipy's least squares on a jitted objective (LM for few parameters, else TRF)."""
    return least_squares(
        lambda v: np.asarray(residuals(jnp.asarray(v))),
        x0,
        jac=lambda v: np.asarray(jac(jnp.asarray(v))),
        method="lm" if n_params <= 32 else "trf",  # MINPACK is slow for many,
        x_scale="jac",
        max_nfev=max_nfev,
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-10,
    )


def fit_map(
    model: BeamModel, *, max_nfev: int = 200, strict: bool = True, likelihood: str = "auto"
) -> FitRecord:
    """MAP estimate, Hessian errors and chi2/DOF of a :class:`BeamModel`, checked.

    The checks of :mod:`beaminfer.infer.checks` are recorded in the result:
    ``contraction`` (prior-to-posterior, per natural parameter, from the Hessian
    covariance against the prior) and ``constrained``; ``chi2_band`` and
    ``chi2_outside_band``; ``patch`` (the patch half-width against the fitted
    beam); ``warnings`` (the messages of the failed checks).

    Parameters
    ----------
    model : BeamModel
        The model and its data.
    max_nfev : int
        Most evaluations of the least-squares solver.
    strict : bool
        Refuse (raise) a fit whose data do not constrain the beam or whose beam is
        too wide for the patch; False says so in a warning on stderr and goes on.
        A chi2/DOF outside its band is always a warning.
    likelihood : {"auto", "exact"}
        Full-rate correlated noise: ``auto`` fits on the crossings' likelihood
        (:mod:`beaminfer.infer.noise_crossings`: a white fit locates the crossings,
        then each is conditioned on its off-beam context), ``exact`` on the whole
        series' O(N) likelihood (:mod:`beaminfer.infer.quasisep`); chi2 is on every
        sample's exact whitened residual either way. Other models: the same.

    Returns
    -------
    dict
        The fit record (see :func:`~beaminfer.formats.products.write_fit`);
        ``_vec`` and ``_cov`` hold the MAP vector and its covariance.

    Raises
    ------
    UnconstrainedError
        ``strict`` and the centroid or width contract by less than
        :data:`~beaminfer.infer.checks.CONTRACTION_MIN` from their prior.
    PatchTooSmallError
        ``strict`` and the patch half-width is below 3.4 fitted major-axis sigmas.
    """
    t0 = time.perf_counter()
    if likelihood not in MAP_LIKELIHOODS:
        raise BeamInferError(f"likelihood must be one of {MAP_LIKELIHOODS}, got {likelihood!r}")
    fast = likelihood == "auto" and noise_crossings.is_full_rate(model)
    if fast:  # full rate, correlated: locate with the white fit, then the crossings
        white = noise_crossings.locating_model(model)
        wres, wjac = white.map_objective
        wsol = _solve(wres, wjac, model.initial_vector(), model.n_params, max_nfev)
        jw = np.asarray(wjac(jnp.asarray(wsol.x)))
        located = model.whiten(wsol.x, np.linalg.inv(jw.T @ jw))
        # a transit whose crossings are too long for blocks keeps the exact series
        fast = all("w_inv" in a for a in located.likelihood_arrays)
    if fast:
        residuals, jac = noise_crossings.crossing_objective(model, located)
        sol = _solve(residuals, jac, wsol.x, model.n_params, max_nfev)
        sol.nfev += wsol.nfev
    else:
        residuals, jac = model.map_objective
        sol = _solve(residuals, jac, model.initial_vector(), model.n_params, max_nfev)
    vec = sol.x
    if not np.all(np.isfinite(vec)):
        raise BeamInferError("MAP fit diverged (non-finite parameters)")
    jm = np.asarray(jac(jnp.asarray(vec)))
    hess = jm.T @ jm
    cov = np.linalg.inv(hess)
    # chi2 on every sample (the exact O(N) whitening at the full rate): one pass
    data_res = model.map_objective[0](jnp.asarray(vec))[: model.n_data] if fast else None
    if data_res is None:
        data_res = model.data_residuals(jnp.asarray(vec))
    chi2 = float(np.sum(np.asarray(data_res) ** 2))
    jd = jm[: jm.shape[0] - model.n_params]
    # effective number of parameters tr(F_data C_post): 1 for a parameter the data fix,
    # less for one (a far ring's pointing offset) that mostly its prior holds
    p_eff = float(np.trace(jd.T @ jd @ cov))
    return fit_record(
        model,
        vec=vec,
        cov=cov,
        chi2=chi2,
        p_eff=p_eff,
        params=propagate(model, vec, cov),
        converged=sol.success,
        n_evaluations=sol.nfev,
        wall_time_s=time.perf_counter() - t0,
        strict=strict,
        likelihood=_map_likelihood_name(model, fast),
    )


def _map_likelihood_name(model: BeamModel, fast: bool) -> str:
    """The MAP fit's likelihood, in words (recorded in the fit)."""
    if fast:
        return f"correlated: {noise_crossings.NAME} (MAP located by a white fit)"
    if model.noise == "white":
        return "white: independent Gaussian samples"
    if noise_crossings.is_full_rate(model):
        return "correlated: exact O(N) series (celerite)"
    return "correlated: per-ring Gaussian blocks"


def format_table(result: dict, truth: dict | None = None) -> str:
    """A Table-2-like text table of the fit."""
    lines = [
        f"model: {result['model']}"
        + (" + pointing" if result["pointing"] else "")
        + f"   events: {', '.join(result['events'])}",
        f"{'parameter':<14}{'value':>14}{'error':>12}" + (f"{'input':>14}" if truth else ""),
    ]
    for name, pe in result["params"].items():
        vals = pe["value"] if isinstance(pe["value"], list) else [pe["value"]]
        errs = pe["error"] if isinstance(pe["error"], list) else [pe["error"]]
        for i, (v, e) in enumerate(zip(vals, errs, strict=True)):
            label = name if len(vals) == 1 else f"{name}[{i}]"
            scale = 100.0 if name in ("x_star", "y_star") else 1.0
            label = label + ("*1e2" if scale != 1 else "")
            row = f"{label:<14}{v * scale:>14.6g}{e * scale:>12.3g}"
            if truth and name in truth:
                tv = truth[name][i] if isinstance(truth[name], list) else truth[name]
                row += f"{tv * scale:>14.6g}"
            lines.append(row)
    lines.append(
        f"chi2/DOF = {result['chi2_dof']:.4f}   (chi2 = {result['chi2']:.1f}, "
        f"DOF = {result['dof']:.1f})"
    )
    if result.get("noise", {}).get("model", "white") != "white":
        lines.append(result["noise_line"] + "; chi2 on whitened residuals")
    return "\n".join(lines)


#: reported parameter -> the TOD attribute holding its simulated value
TRUTH_ATTRS = {
    "sigma_arcmin": "true_sigma_arcmin",
    "x_star": "true_x_star",
    "y_star": "true_y_star",
    "r": "true_r",
    "eps_deg": "true_eps_deg",
}


def _attr_float(attrs, key) -> float | None:
    """A finite float attribute, else None (absent, empty or not a number)."""
    try:
        value = float(attrs[key])
    except (KeyError, TypeError, ValueError):
        return None
    return value if np.isfinite(value) else None


def truth_from_attrs(model: BeamModel) -> dict | None:
    """The simulation's true reported parameters, as far as the TODs carry them.

    Parameters
    ----------
    model : BeamModel
        The model whose transits' ``true_*`` attributes are read.

    Returns
    -------
    dict or None
        The reported parameters with a finite ``true_*`` attribute (``r`` and
        ``eps_deg`` for the elliptical and hermite models only; ``r_k_mk`` only when every
        transit has one); a missing one is left out. None when none is known.
    """
    a = model.transits[0].attrs
    elliptic = "g1" in model.beam_names
    names = [n for n in TRUTH_ATTRS if elliptic or n not in ("r", "eps_deg")]
    out = {}
    for name in names:
        value = _attr_float(a, TRUTH_ATTRS[name])
        if value is not None:
            out[name] = value
    if "sigma_arcmin" not in out:  # not a Gaussian-beam simulation: no beam truth to show
        return None
    r_k = [_attr_float(t.attrs, "true_r_k_mk") for t in model.transits]
    if all(v is not None for v in r_k):
        out["r_k_mk"] = r_k
    return out


def truth_vector(model: BeamModel) -> np.ndarray | None:
    """The true parameters as a flat natural vector (pointing offsets included).

    None when the TODs do not carry every true parameter of the model. The
    Gauss-Hermite coefficients of a ``hermite<n>`` model are 0 (a Gaussian-beam
    simulation is the only one with true beam parameters).
    """
    t = truth_from_attrs(model)
    needed = ("sigma_arcmin", "x_star", "y_star", "r_k_mk")
    needed += ("r", "eps_deg") if "g1" in model.beam_names else ()
    if t is None or any(name not in t for name in needed):
        return None
    p = natural(t, model.x_star_nominal, model.y_star_nominal)
    p["log_r_k"] = np.log(t["r_k_mk"])
    p.update({name: 0.0 for name in model.beam_names if name not in p})
    if model.pointing:
        for i, tr in enumerate(model.transits):
            p[f"offset_{i}"] = np.zeros((tr.n_rings, 2))
    return np.asarray(model.pack(p))
