"""Helpers shared by the test modules (fixtures live in conftest.py)."""

from __future__ import annotations

import gzip
import json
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


def imo_quat(theta_deg, phi_deg, psi_deg):
    """A detector theta from the boresight towards azimuth phi, turned by psi about z_D."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYZ", [phi_deg, theta_deg, psi_deg], degrees=True).as_quat()


#: The IMO fixture's detectors (tests/ingest/test_imo.py, the LiteBIRD channel campaign):
#: name, channel, nu, fwhm, ell, psi_rad, net, fknee_mhz, alpha, quat
IMO_DETECTORS = [
    ("001_M1_140_T", "M1-140", 140.0, 30.8, 1.0, 0.0, 54.0, 20.0, 1.0, [0.0, 0.0, 0.0, 1.0]),
    ("001_M1_140_B", "M1-140", 140.0, 30.8, 1.05, 0.4, 54.0, 20.0, 1.0, list(imo_quat(3, 30, 10))),
    ("002_M1_140_T", "M1-140", 140.0, 31.2, 1.1, -0.7, 55.5, 25.0, 1.2, list(imo_quat(7, 200, -40))),  # noqa: E501
    ("003_L1_040_T", "L1-040", 40.0, 70.5, 1.0, 0.0, 114.6, 20.0, 1.0, list(imo_quat(9, 90, 0))),
]  # fmt: skip


def write_imo(tmp_path, *, superseded: bool = True, gz: bool = False):
    """A hand-written IMO flat file (litebird_sim's layout, not produced by it):
    satellite/{MFT,LFT}/channel/detector, one release (and an older one)."""
    files, quantities, children = [], [], {}
    for i, (name, ch, nu, fwhm, ell, psi, net, fk, alpha, q) in enumerate(IMO_DETECTORS):
        ent, qty = f"ent-{i}", f"qty-{i}"
        children.setdefault(ch, []).append({"uuid": ent, "name": name})
        quantities.append({"uuid": qty, "name": "detector_info", "entity": ent})
        meta = {
            "name": name,
            "wafer": "W00",
            "channel": ch,
            "bandcenter_ghz": nu,
            "bandwidth_ghz": 0.3 * nu,
            "fwhm_arcmin": fwhm,
            "ellipticity": ell,
            "psi_rad": psi,
            "pol_angle_rad": 0.25 * i,
            "net_ukrts": net,
            "fknee_mhz": fk,
            "fmin_hz": 1e-5,
            "alpha": alpha,
            "sampling_rate_hz": 31.0 if ch.startswith("M") else 19.0,
            "quat": [float(v) for v in q],
        }
        files.append(
            {
                "uuid": f"df-{i}",
                "name": "detector_info",
                "upload_date": "2024-01-02 00:00:00+00:00",
                "metadata": meta,
                "quantity": qty,
                "spec_version": "1.0",
                "dependencies": [],
            }
        )
    if superseded:  # an older version of detector 0, in the older release only
        old = json.loads(json.dumps(files[0]))
        old.update(uuid="df-old", upload_date="2023-01-01 00:00:00+00:00")
        old["metadata"]["fwhm_arcmin"] = 40.0
        files.append(old)
    tree = {
        "uuid": "sat",
        "name": "satellite",
        "children": [
            {"uuid": f"tel-{ch}", "name": ch, "children": [{"uuid": f"c-{ch}", "children": d}]}
            for ch, d in children.items()
        ],
    }
    imo = {
        "instrumentdb": {"version": "1.0.0"},
        "entities": [tree],
        "format_specifications": [],
        "quantities": quantities,
        "data_files": files,
        "releases": [
            {"tag": "v0.9", "data_files": ["df-old"] + [f"df-{i}" for i in range(1, 4)]},
            {"tag": "v1.0", "data_files": [f"df-{i}" for i in range(4)]},
        ],
    }
    path = tmp_path / ("imo.json.gz" if gz else "imo.json")
    text = json.dumps(imo)
    if gz:
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path
