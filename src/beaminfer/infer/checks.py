"""Is the answer worth reading? Checks of a fit or posterior against the data it came from.

Three checks, each recorded in the products and said on stderr (one line) when it fails:

- **contraction** of each natural parameter from its prior to its posterior,
  ``c = 1 - var_posterior / var_prior`` in the natural parametrization of
  :mod:`beaminfer.infer.params` (``dx_arcmin``, ``dy_arcmin``, ``log_sigma``, ``g1``,
  ``g2``, ``log_r_k``, the pointing offsets). ``c`` is 1 for a parameter the data
  fix, 0 for one they leave at its prior (a posterior that *is* the prior: no
  planet in the patch, or a planet too faint). The beam is *constrained* when the
  centroid (``dx_arcmin``, ``dy_arcmin``) and width (``log_sigma``) each have
  ``c >= CONTRACTION_MIN`` (0.9); paper Jupiter I gives ``c > 0.9999``, the same TOD with
  its planet signal removed 0.2-0.4 for ``log_sigma`` and 0.3-0.7 for the centroid
  (eight noise draws), with 3 % of its signal 0.98.
- **chi2/DOF** against its band ``1 +- CHI2_BAND_SIGMAS * sqrt(2 / DOF)``: outside it
  the model does not describe the data (misfit: a wrong beam model, an unmodelled
  pointing error or smearing), the noise level in the TOD is wrong, or the noise is
  correlated (1/f).
- **the patch against the beam**: the patch half-width recorded in the TOD
  (``patch_half_width_deg``, else the embedded scenario's) must reach
  ``PATCH_BEAM_SIGMAS`` (3.4) fitted major-axis sigmas ``sigma_+ = sigma sqrt(r)``
  (the -25 dB contour), else the fit sees only the beam's core.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from beaminfer.config.scenario import PATCH_BEAM_SIGMAS, embedded_scenario
from beaminfer.errors import BeamInferError

#: Smallest prior-to-posterior contraction of the centroid and width for a constrained beam.
CONTRACTION_MIN = 0.9
#: The parameters whose contraction decides whether the data constrain the beam.
BEAM_CORE = ("dx_arcmin", "dy_arcmin", "log_sigma")
#: Half-width of the chi2/DOF band in units of its standard deviation sqrt(2 / DOF).
CHI2_BAND_SIGMAS = 5.0


class UnconstrainedError(BeamInferError):
    """The data do not constrain the beam (its posterior is about its prior)."""


class PatchTooSmallError(BeamInferError):
    """The fitted beam is too wide for the TOD's patch."""


def warn(message: str) -> None:
    """Print a one-line warning on stderr (``beaminfer: warning: ...``).

    Parameters
    ----------
    message : str
        The warning, one line.
    """
    print(f"beaminfer: warning: {message}", file=sys.stderr, flush=True)


def contraction(layout, post_var, prior_sd) -> dict:
    """Prior-to-posterior contraction ``1 - var_post / var_prior`` per natural parameter.

    Parameters
    ----------
    layout : list of (str, tuple)
        ``BeamModel.layout()``: the parameters and shapes of the flat vector.
    post_var : array_like
        Posterior variance of each entry of the flat vector (the diagonal of the
        Hessian covariance, or the draws' variance).
    prior_sd : array_like
        Prior standard deviation of each entry.

    Returns
    -------
    dict
        A float per scalar parameter, a list per transit for ``log_r_k``, and for
        each pointing-offset block ``offset_<i>`` its smallest and median value
        (``{"min": ..., "median": ...}``).
    """
    c = 1.0 - np.asarray(post_var, dtype=float) / np.asarray(prior_sd, dtype=float) ** 2
    out, k = {}, 0
    for name, shape in layout:
        size = int(np.prod(shape)) if shape else 1
        block = c[k : k + size]
        k += size
        if not shape:
            out[name] = float(block[0])
        elif name.startswith("offset_"):
            out[name] = {"min": float(block.min()), "median": float(np.median(block))}
        else:
            out[name] = block.tolist()
    return out


def unconstrained_message(contr: dict, where: str) -> str | None:
    """The reason the beam is not constrained, or None when it is.

    Parameters
    ----------
    contr : dict
        :func:`contraction` of a fit or posterior.
    where : str
        ``"MAP fit"`` or ``"posterior"``, for the message.

    Returns
    -------
    str or None
        A one-line message naming the parameters below :data:`CONTRACTION_MIN`.
    """
    low = {n: contr[n] for n in BEAM_CORE if n in contr and not contr[n] >= CONTRACTION_MIN}
    if not low:
        return None
    shown = ", ".join(f"{n} {v:.3g}" for n, v in low.items())
    return (
        f"the data do not constrain the beam: the {where}'s prior-to-posterior contraction "
        f"(1 - var_post/var_prior) is {shown}, below {CONTRACTION_MIN:g}; the posterior is "
        "about the prior (no planet signal in the patch?)"
    )


def chi2_check(chi2_dof: float, dof: float) -> dict:
    """chi2/DOF against its band ``1 +- CHI2_BAND_SIGMAS sqrt(2 / DOF)``.

    Parameters
    ----------
    chi2_dof : float
        The reduced chi2.
    dof : float
        Its degrees of freedom.

    Returns
    -------
    dict
        ``band`` (lo, hi), ``outside`` (bool) and, when outside, ``message``.
    """
    half = CHI2_BAND_SIGMAS * math.sqrt(2.0 / dof) if dof > 0 else math.inf
    lo, hi = 1.0 - half, 1.0 + half
    outside = not (lo <= chi2_dof <= hi)
    out = {"band": [lo, hi], "outside": bool(outside)}
    if outside:
        out["message"] = (
            f"chi2/DOF = {chi2_dof:.4g} lies outside 1 +- {CHI2_BAND_SIGMAS:g} sqrt(2/DOF) = "
            f"[{lo:.4g}, {hi:.4g}] (DOF {dof:.1f}): the model does not describe the data "
            "(model misfit), the TOD's noise level is wrong, or the noise is correlated; "
            "the errors are not to be trusted"
        )
    return out


def patch_half_width_deg(attrs) -> float | None:
    """The patch half-width of a TOD (deg): its attribute, else its embedded scenario's.

    Parameters
    ----------
    attrs : mapping
        The TOD's attributes.

    Returns
    -------
    float or None
        None when neither is known.
    """
    try:
        value = float(attrs["patch_half_width_deg"])
        return value if math.isfinite(value) else None
    except (KeyError, TypeError, ValueError):
        pass

    try:
        sc = embedded_scenario(attrs)
    except BeamInferError:
        return None
    return None if sc is None else float(sc.scanning.patch_half_width_deg)


def patch_check(params: dict, attrs) -> dict | None:
    """The patch half-width against ``PATCH_BEAM_SIGMAS`` fitted major-axis sigmas.

    Parameters
    ----------
    params : dict
        Reported parameters with ``sigma_arcmin`` (and ``r``, elliptical model), as
        floats or ``{"value": ...}`` records.
    attrs : mapping
        The TOD's attributes (see :func:`patch_half_width_deg`).

    Returns
    -------
    dict or None
        ``patch_half_width_deg``, ``sigma_major_arcmin``, ``needed_deg``,
        ``too_small`` and, when too small, ``message``; None when the patch is unknown.
    """
    half = patch_half_width_deg(attrs)
    if half is None:
        return None

    def value(name, default):
        v = params.get(name, default)
        return float(v["value"] if isinstance(v, dict) else v)

    sigma_major = value("sigma_arcmin", math.nan) * math.sqrt(max(value("r", 1.0), 1.0))
    needed = PATCH_BEAM_SIGMAS * sigma_major / 60.0
    out = {
        "patch_half_width_deg": half,
        "sigma_major_arcmin": sigma_major,
        "needed_deg": needed,
        "too_small": bool(not half >= needed),
    }
    if out["too_small"]:
        out["message"] = (
            f"the fitted beam is too wide for the TOD's patch: patch_half_width_deg = "
            f"{half:g} deg is below {PATCH_BEAM_SIGMAS:g} fitted major-axis sigmas "
            f"(sigma_+ = {sigma_major:.4g} arcmin, {PATCH_BEAM_SIGMAS:g} sigma_+ = "
            f"{needed:.3g} deg): the fit sees only the beam's core and its width is not "
            "to be trusted"
        )
    return out
