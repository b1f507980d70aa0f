"""The study's beams from the ``[cmb]`` configuration, as :class:`OffAxisBeam` objects."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam
from beaminfer.studies.cmb.config import CmbConfig, RealisticBeam
from beaminfer.studies.cmb.study import OffAxisBeam, gaussian_beam, standin_realistic_beam


def physical_optics_offaxis(rb: RealisticBeam) -> OffAxisBeam:
    """The physical-optics grid beam (issue 6) as the study's realistic beam.

    Parameters
    ----------
    rb : RealisticBeam
        The ``[cmb.realistic]`` table, ``kind = "physical_optics"``; the grid is centred on
        its (x0, y0) (default: the Table 2 elliptical fit's centre).

    Returns
    -------
    OffAxisBeam
    """
    gb = physical_optics_beam(load_physical_optics(rb.grid_file))
    half = float(min(abs(gb.u_rad[0]), abs(gb.u_rad[-1]), abs(gb.v_rad[0]), abs(gb.v_rad[-1])))
    return OffAxisBeam(
        name="realistic",
        response=gb.response_offset,
        x0=float(rb.x0),
        y0=float(rb.y0),
        theta_max_rad=half,
        params={"kind": "physical_optics", "grid_file": rb.grid_file},
        description=f"physical-optics beam from {Path(rb.grid_file).name} "
        f"(grid {gb.u_rad.size}x{gb.v_rad.size})",
    )


def standin_offaxis(rb: RealisticBeam) -> OffAxisBeam:
    """The stand-in realistic beam with the parameters of ``[cmb.realistic]``.

    Parameters
    ----------
    rb : RealisticBeam
        The ``[cmb.realistic]`` table, ``kind = "standin"``.

    Returns
    -------
    OffAxisBeam
    """
    return standin_realistic_beam(
        sigma_arcmin=rb.sigma_arcmin,
        r=rb.r,
        eps_deg=rb.eps_deg,
        x0=rb.x0,
        y0=rb.y0,
        amplitude=rb.lobe_amplitude,
        offset_sigma=rb.lobe_offset_sigma,
        width_sigma=rb.lobe_width_sigma,
    )


def build_beams(cfg: CmbConfig, names) -> dict[str, OffAxisBeam]:
    """:class:`OffAxisBeam` objects for ``names`` from the configuration.

    Parameters
    ----------
    cfg : CmbConfig
        The ``[cmb]`` configuration (Table 2 defaults).
    names : iterable of str
        Among "realistic", "elliptical", "circular".

    Returns
    -------
    dict
        Name -> beam, in the order of ``names``.
    """
    beams = {}
    for name in names:
        if name in ("circular", "elliptical"):
            beams[name] = gaussian_beam(name, **dataclasses.asdict(getattr(cfg, name)))
        elif cfg.realistic.kind == "physical_optics":
            beams[name] = physical_optics_offaxis(cfg.realistic)
        else:
            beams[name] = standin_offaxis(cfg.realistic)
    return beams
