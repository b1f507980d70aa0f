"""The input (true) beam a scenario describes: the one scenario -> beam function.

A scenario's ``[beam]`` is either ``kind = "gaussian"`` (Eq. 1 with the scenario's
sigma, r, eps and centre: :class:`~beaminfer.instrument.beams.GaussianBeam`) or
``kind = "grid"`` (a GRASP grid or physical-optics file:
:func:`~beaminfer.instrument.realistic.load_grid_beam`). The simulator draws its TODs from
this beam, the window's truth and the beam check compare with it.
"""

from __future__ import annotations

from beaminfer.instrument.beams import GaussianBeam
from beaminfer.instrument.realistic import load_grid_beam


def scenario_beam(sc):
    """The scenario's input beam: a GaussianBeam, or the GridBeam of a grid scenario.

    Parameters
    ----------
    sc : beaminfer.config.scenario.Scenario
        A loaded scenario.

    Returns
    -------
    GaussianBeam or GridBeam
        The beam the scenario's TODs are (or would be) simulated with.

    Raises
    ------
    BeamInferError
        The grid file cannot be read.
    """
    b = sc.beam
    if b.kind == "gaussian":
        return GaussianBeam(b.sigma_arcmin, b.r, b.eps_deg, b.x_star, b.y_star)
    return load_grid_beam(sc)
