"""Helpers shared by the test modules (fixtures live in conftest.py)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def simulate_one(scenario_path, out_dir, **overrides):
    """Simulate a scenario file (with ``with_overrides`` sections) into ``out_dir``.

    Parameters
    ----------
    scenario_path : path-like
        A scenario TOML file.
    out_dir : path-like
        Where the TODs go (overwritten).
    **overrides
        Sections to replace, as :func:`beaminfer.config.scenario.with_overrides` takes.

    Returns
    -------
    list of Path
        The TOD files.
    """
    from beaminfer.config.scenario import load, with_overrides
    from beaminfer.simulate.run import simulate

    sc = load(scenario_path)
    if overrides:
        sc = with_overrides(sc, **overrides)
    return simulate(sc, out_dir, force=True, progress=False)


#: The shared simulated transits (folder under the session's ``sim_dir``, scenario file):
#: paper Jupiter I with its Gaussian beam, and the physical-optics beam of Table 2.
SHARED_TRANSITS = {
    "gaussian": ("paper_jupiter1_elliptical", "paper_jupiter1_elliptical.toml"),
    "realistic": ("realistic_alpha80", "paper_realistic_alpha80.toml"),
}


def shared_transit(sim_dir, which: str) -> Path:
    """The Jupiter I TOD of a shared scenario, simulated once per session into ``sim_dir``.

    Parameters
    ----------
    sim_dir : Path
        The session's folder of shared simulations (the ``sim_dir`` fixture).
    which : {"gaussian", "realistic"}
        A key of :data:`SHARED_TRANSITS`.

    Returns
    -------
    Path
        ``sim_dir/<folder>/jupiter_1.nc``.
    """
    folder, scenario = SHARED_TRANSITS[which]
    path = Path(sim_dir) / folder / "jupiter_1.nc"
    if not path.exists():
        simulate_one(MODELS / scenario, path.parent)
    return path


def map_fit(tod, kind: str):
    """The beam model ``kind`` of one TOD and its MAP fit (not strict: no convergence error).

    Parameters
    ----------
    tod : path-like
        A TOD file.
    kind : str
        Beam model: "elliptical", "circular", "hermite<n>".

    Returns
    -------
    tuple
        ``(model, fit)``: the :class:`~beaminfer.infer.models.BeamModel` and
        :func:`~beaminfer.infer.fit.fit_map`'s result.
    """
    from beaminfer.infer.fit import fit_map
    from beaminfer.infer.products import build_model

    model = build_model([str(tod)], kind)
    return model, fit_map(model, strict=False)


def healpy_window(response, centre, lmax, nside):
    """Brute force: the beam about the pole of a HEALPix map, map2alm, m = 0, B_0 = 1.

    ``response(x, y)`` in direction cosines; ``centre`` (x, y) is put at the pole; the map
    is cut at theta = 0.5 rad.
    """
    import healpy as hp
    import numpy as np

    theta, phi = hp.pix2ang(nside, np.arange(hp.nside2npix(nside)))
    x = np.sin(theta) * np.cos(phi) + centre[0]
    y = np.sin(theta) * np.sin(phi) + centre[1]
    m = np.where(theta < 0.5, response(x, y), 0.0)
    alm = hp.map2alm(m, lmax=lmax, mmax=0, iter=3)
    ell = np.arange(lmax + 1)
    return (alm.real / alm.real[0]) / np.sqrt(2 * ell + 1)


def jupiter_seen_from_l2(jd_tdb):
    """Jupiter's apparent direction from beaminfer's L2 model (light time, aberration)."""
    from beaminfer.geometry.ephemeris import (
        L2_ORIGIN_BODY,
        Orbit,
        apparent_direction,
        tabulate_body,
    )

    jd0 = float(jd_tdb[0])
    sun = tabulate_body("sun", jd0, jd_tdb[-1])
    orbit = Orbit(sun, tabulate_body(L2_ORIGIN_BODY, jd0, jd_tdb[-1]), jd_ref=jd0)
    body = tabulate_body("jupiter", jd0, jd_tdb[-1])
    return apparent_direction(body, orbit, jd_tdb, light_time=True, aberration=True)
