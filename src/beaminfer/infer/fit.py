"""MAP fits: regularised least squares (Gaussian priors as extra residuals), with
Gauss-Newton Hessian errors, chi2/DOF and DOF, as in the paper's Table 2."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from beaminfer import __version__
from beaminfer.errors import BeamInferError
from beaminfer.infer.models import BeamModel
from beaminfer.infer.params import REPORTED, natural, reported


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


def fit_map(model: BeamModel, *, max_nfev: int = 200) -> dict:
    """MAP estimate, Hessian errors and chi2/DOF of a :class:`BeamModel`."""
    t0 = time.perf_counter()
    residuals, jac = model.map_objective
    x0 = model.initial_vector()
    sol = least_squares(
        lambda v: np.asarray(residuals(jnp.asarray(v))),
        x0,
        jac=lambda v: np.asarray(jac(jnp.asarray(v))),
        method="lm" if model.n_params <= 32 else "trf",  # MINPACK is slow for many,
        x_scale="jac",
        max_nfev=max_nfev,
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-10,
    )
    vec = sol.x
    if not np.all(np.isfinite(vec)):
        raise BeamInferError("MAP fit diverged (non-finite parameters)")
    jm = np.asarray(jac(jnp.asarray(vec)))
    hess = jm.T @ jm
    cov = np.linalg.inv(hess)
    chi2 = float(np.sum(np.asarray(model.data_residuals(jnp.asarray(vec))) ** 2))
    n_free = model.n_params
    jd = jm[: model.n_data]
    # effective number of parameters tr(F_data C_post): 1 for a parameter the data fix,
    # less for one (a far ring's pointing offset) that mostly its prior holds
    p_eff = float(np.trace(jd.T @ jd @ cov))
    dof = model.n_data - p_eff
    return {
        "beaminfer_version": __version__,
        "model": model.kind,
        "pointing": model.pointing,
        "smearing": model.smearing,
        "files": [t.path for t in model.transits],
        "events": [t.event for t in model.transits],
        "n_data": model.n_data,
        "n_params": n_free,
        "p_eff": p_eff,
        "dof": dof,
        "chi2": chi2,
        "chi2_dof": chi2 / dof,
        "params": propagate(model, vec, cov),
        "natural": {"names": [n for n, _ in model.layout()], "vector": vec.tolist()},
        "covariance": cov.tolist() if n_free <= 64 else None,
        "converged": bool(sol.success),
        "n_evaluations": int(sol.nfev),
        "wall_time_s": time.perf_counter() - t0,
        "_cov": cov,
        "_vec": vec,
    }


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
    return "\n".join(lines)


def truth_from_attrs(model: BeamModel) -> dict | None:
    """The simulation's true reported parameters, when the TODs carry them."""
    a = model.transits[0].attrs
    if "true_sigma_arcmin" not in a:
        return None
    out = {
        "sigma_arcmin": float(a["true_sigma_arcmin"]),
        "x_star": float(a["true_x_star"]),
        "y_star": float(a["true_y_star"]),
        "r_k_mk": [float(t.attrs["true_r_k_mk"]) for t in model.transits],
    }
    if model.kind == "elliptical":
        out["r"] = float(a["true_r"])
        out["eps_deg"] = float(a["true_eps_deg"])
    return out


def truth_vector(model: BeamModel) -> np.ndarray | None:
    """The true parameters as a flat natural vector (pointing offsets included)."""
    t = truth_from_attrs(model)
    if t is None:
        return None
    p = natural(t, model.x_star_nominal, model.y_star_nominal)
    p["log_r_k"] = np.log(t["r_k_mk"])
    if model.pointing:
        for i, tr in enumerate(model.transits):
            p[f"offset_{i}"] = np.zeros((tr.n_rings, 2))
    return np.asarray(model.pack(p))
