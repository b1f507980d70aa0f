"""The recovered beam against the input beam: beam_model.json of a run.

The posterior-mean beam of the run's model (natural parameters averaged over the
draws, the Gauss-Hermite series included) is evaluated on a grid around the beam
centre beside the scenario's input beam (the simulator's own: Eq. 1 or the grid
beam), both normalised to their peak. The record holds the difference map (as a
fraction of the peak), its largest value inside the input's -20 dB contour, and the
main-beam solid angles on the sphere of both (the model's by
:func:`beaminfer.beams.shapelets.sphere_solid_angle_sr`, per unit peak; the input's
from the simulator, :func:`beaminfer.instrument.solid_angle.main_beam_solid_angle_sr`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from beaminfer.beams import registry, shapelets
from beaminfer.beams.scenario import scenario_beam
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.formats.files import write_json_atomic
from beaminfer.formats.posterior import read_posterior
from beaminfer.formats.products import jsonable
from beaminfer.formats.provenance import version_record
from beaminfer.instrument.solid_angle import main_beam_solid_angle_sr

#: Name of the product.
BEAM_MODEL_JSON = "beam_model.json"
#: Half width of the map, in units of the fitted sigma.
HALF_WIDTH_SIGMA = 4.0
#: Pixels per side of the map.
MAP_PIXELS = 81
#: The contour inside which the beams are compared (dB of the input's peak).
MATCH_LEVEL_DB = -20.0


def mean_beam(post) -> dict:
    """Natural parameters of the posterior-mean beam and its order.

    Parameters
    ----------
    post : xarray.Dataset
        The posterior group (``log_sigma``, ``x_star``, ``y_star``; ``g1``, ``g2`` and
        ``a<i><j>`` where the model has them).

    Returns
    -------
    dict
        ``sigma_rad``, ``g1``, ``g2``, ``x_star``, ``y_star``, ``order``, ``coeffs``.
    """
    kind = str(post.attrs.get("model", ""))
    order = registry.order_of(kind)

    def m(name, default=0.0):
        return float(post[name].mean()) if name in post else default

    return {
        "sigma_rad": math.exp(m("log_sigma")) * RAD_PER_ARCMIN,
        "g1": m("g1"),
        "g2": m("g2"),
        "x_star": m("x_star"),
        "y_star": m("y_star"),
        "order": order,
        "coeffs": {k: m(k) for k in shapelets.shape_names(kind)} if order else {},
    }


def model_response(beam: dict, x, y) -> np.ndarray:
    """The model beam of :func:`mean_beam` at direction cosines (x, y)."""
    from beaminfer.infer.physics import hermite_response

    return np.asarray(
        hermite_response(
            x - beam["x_star"],
            y - beam["y_star"],
            beam["sigma_rad"],
            beam["g1"],
            beam["g2"],
            beam["coeffs"],
            beam["order"],
            np,
        )
    )


def beam_record(posterior_path, true_beam) -> dict:
    """The recovered-vs-input beam record of a posterior (see the module docstring).

    Parameters
    ----------
    posterior_path : path-like or xarray.Dataset
        The run's posterior file, or its posterior group.
    true_beam : GaussianBeam or GridBeam or None
        The scenario's input beam (:func:`beaminfer.beams.scenario.scenario_beam`); None:
        no comparison.

    Returns
    -------
    dict
        ``model``, ``order``, the mean beam, ``omega_sphere_sr`` / ``omega_plane_sr``
        per unit peak, and with an input beam ``input`` (its solid angles),
        ``u_arcmin``, ``v_arcmin`` (map axes, offsets from the fitted centre),
        ``difference`` (recovered - input, fraction of the peak, rows along u),
        ``input_db`` (the input in dB), ``max_abs_difference_in_contour`` and
        ``omega_sphere_rel_diff``.
    """
    post = posterior_path
    if not hasattr(post, "data_vars"):
        post = read_posterior(posterior_path).posterior
    beam = mean_beam(post)
    half = HALF_WIDTH_SIGMA * beam["sigma_rad"]
    axis = np.linspace(-half, half, MAP_PIXELS)
    uu, vv = np.meshgrid(axis, axis, indexing="ij")
    x, y = beam["x_star"] + uu, beam["y_star"] + vv
    rec = model_response(beam, x, y)
    fine = np.linspace(-1.5 * beam["sigma_rad"], 1.5 * beam["sigma_rad"], 301)
    fu, fv = np.meshgrid(fine, fine, indexing="ij")
    peak = float(np.max(model_response(beam, beam["x_star"] + fu, beam["y_star"] + fv)))
    sphere, plane = shapelets.sphere_solid_angle_sr(
        beam["sigma_rad"],
        beam["g1"],
        beam["g2"],
        beam["x_star"],
        beam["y_star"],
        beam["coeffs"],
        beam["order"],
    )
    out = {
        "model": str(post.attrs.get("model", "")),
        "order": beam["order"],
        "mean_beam": {k: v for k, v in beam.items() if k != "coeffs"} | beam["coeffs"],
        "peak": peak,
        "omega_sphere_sr": float(sphere) / peak,
        "omega_plane_sr": float(plane) / peak,
    }
    if true_beam is None:
        return out
    truth = np.asarray(true_beam.response(x, y), float)
    diff = rec / peak - truth
    inside = truth >= 10.0 ** (MATCH_LEVEL_DB / 10.0)
    t_sphere, t_plane = main_beam_solid_angle_sr(true_beam)
    out.update(
        {
            "input": {"omega_sphere_sr": t_sphere, "omega_plane_sr": t_plane},
            "omega_sphere_rel_diff": out["omega_sphere_sr"] / t_sphere - 1.0,
            "match_level_db": MATCH_LEVEL_DB,
            "max_abs_difference_in_contour": float(np.max(np.abs(diff[inside]))),
            "u_arcmin": (axis / RAD_PER_ARCMIN).tolist(),
            "v_arcmin": (axis / RAD_PER_ARCMIN).tolist(),
            "difference": np.round(diff, 8).tolist(),
            "input_db": np.round(10.0 * np.log10(np.maximum(truth, 1e-12)), 4).tolist(),
        }
    )
    return out


def write_beam_record(posterior_path, sc, out_dir) -> list:
    """Write ``beam_model.json`` of the run's posterior against the scenario's input beam.

    Parameters
    ----------
    posterior_path : path-like
        The chosen model's posterior.
    sc : Scenario
        The scenario (its beam is the input).
    out_dir : path-like
        The run directory.

    Returns
    -------
    list of Path
        The one file.
    """
    record = {**version_record(), **jsonable(beam_record(posterior_path, scenario_beam(sc)))}
    return [write_json_atomic(Path(out_dir) / BEAM_MODEL_JSON, record, force=True)]
