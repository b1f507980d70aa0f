"""The truth of a ``hermite<n>`` ensemble: the beam shape fixed, noise and pointing varying.

A Gauss-Hermite model fitted to a beam that is not in its family (the physical-optics
grid beam) has no scenario-given truth; its *pseudo-truth* is the model closest to the
beam: the MAP fit of the model to the noiseless transit (:func:`noiseless_fit`). Each
simulation keeps the beam shape (the grid, or the scenario's Gaussian) and its amplitude,
and varies

- the pointing: in ``sbc`` mode the beam centre is moved by (dx, dy) drawn from the
  model's prior of the centroid offsets (the whole beam moves: the scenario's x*, y*);
  in ``coverage`` mode it stays;
- the noise (the simulation's seed).

The truth of a simulation is the noiseless fit of that same transit (the moved beam as the
scan samples it), not the fit at the scenario's centre (:func:`reference`) moved by the
drawn offset: the best-fitting model of a moved beam need not be the moved best-fitting
model (in the 100-simulation SBC of docs/validation.md the two gave the same verdicts).

The amplitude stays the scenario's: the pseudo-truth is not the beam, its residual grows
with the signal, so an amplitude drawn from the prior (up to several times the
scenario's) would test the model's misfit at a signal-to-noise the data never have
(measured: chi2/DOF 1.18 for such a draw), not the posterior's calibration.

The ranked parameters are the Gaussian part and log r_k
(:func:`~beaminfer.products.calibration.config.param_names`).
"""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np

from beaminfer.config.scenario import with_overrides
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.products.calibration.config import param_names


def noiseless_fit(runner, ds) -> dict:
    """The model's MAP fit to the signal of a simulated transit alone: its pseudo-truth.

    Parameters
    ----------
    runner : SimulationRunner
        The ensemble's runner (its model, priors and noise options).
    ds : xarray.Dataset
        A simulated transit (its ``signal_mk``; the noise is left out).

    Returns
    -------
    dict
        The natural beam parameters and ``log_r_k`` (floats).
    """
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.models import BeamModel

    clean = ds.copy()
    clean["total_mk"] = clean["signal_mk"]  # noiseless: the model closest to the beam
    td = runner._transit_data(clean, 1.0)
    model = BeamModel(runner.cfg.model, [td], **runner.model_options(td))
    with contextlib.redirect_stderr(io.StringIO()):  # chi2/DOF ~ 0 of noiseless data: no warning
        fit = fit_map(model, strict=False)
    nat = model.unpack(np.asarray(fit["_vec"]))
    return {k: float(np.asarray(nat[k]).ravel()[0]) for k in (*model.beam_names, "log_r_k")}


def reference(runner) -> tuple[dict, float]:
    """The pseudo-true natural beam parameters and ln(model amplitude / grid peak amplitude).

    The noiseless fit (:func:`noiseless_fit`) of the transit at the scenario's centre.

    Parameters
    ----------
    runner : SimulationRunner
        The ensemble's runner (its scene, priors and noise options); the result is
        kept on it.

    Returns
    -------
    tuple
        (natural beam parameters of the noiseless MAP fit, ln(r_k_model / true_r_k)).
    """
    cached = getattr(runner, "_hermite_reference", None)
    if cached is not None:
        return cached
    from beaminfer.simulate.run import simulate_transit

    s = runner.scene
    sc = s.scenario
    ds = simulate_transit(sc, s.geometry, s.planet, s.number, s.ring_ids, 0)
    ds.attrs["x_star_nominal"], ds.attrs["y_star_nominal"] = sc.beam.x_star, sc.beam.y_star
    fit = noiseless_fit(runner, ds)
    ln_c = fit.pop("log_r_k") - math.log(float(ds.attrs["true_r_k_mk"]))
    runner._hermite_reference = (fit, ln_c)
    return runner._hermite_reference


def simulate_hermite(runner, index: int):
    """Simulation ``index`` of a ``hermite<n>`` ensemble (see the module docstring).

    Parameters
    ----------
    runner : SimulationRunner
        The ensemble's runner.
    index : int
        The simulation's number.

    Returns
    -------
    tuple
        ``(truth, transit, sim_seed)`` as :meth:`SimulationRunner.simulate`.
    """
    from beaminfer.simulate.run import simulate_transit

    cfg, s = runner.cfg, runner.scene
    sc = s.scenario
    x0, y0 = sc.beam.x_star, sc.beam.y_star
    names = param_names(cfg.model)
    rng = np.random.default_rng([cfg.seed, index, 7])
    z = {k: float(rng.standard_normal()) for k in names}
    sim_seed = int(np.random.default_rng([cfg.seed, index, 11]).integers(2**31))
    sim_sc = sc
    if cfg.mode == "sbc":
        spec = runner.beam_prior()
        shift = {k: spec.mean[k] + spec.sd[k] * z[k] for k in ("dx_arcmin", "dy_arcmin")}
        sim_sc = with_overrides(
            sc,
            beam={
                "x_star": x0 + shift["dx_arcmin"] * RAD_PER_ARCMIN,
                "y_star": y0 + shift["dy_arcmin"] * RAD_PER_ARCMIN,
            },
        )
    ds = simulate_transit(sim_sc, s.geometry, s.planet, s.number, s.ring_ids, sim_seed)
    ds.attrs["x_star_nominal"], ds.attrs["y_star_nominal"] = x0, y0
    # the pseudo-truth of this very transit (the moved beam as the scan samples it)
    truth = noiseless_fit(runner, ds)
    td = runner._transit_data(ds, cfg.noise_scale_in_likelihood)
    return {k: truth[k] for k in names}, td, sim_seed
