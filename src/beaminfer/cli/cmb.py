"""``beaminfer cmb-tod``: CMB-sky TODs through several beams and their differences (Sect. 3.3).

Reads the ``[cmb]`` table of a scenario TOML (all keys optional; see
docs/cmb_convolution.md), convolves one seeded CMB realisation with each beam
along the scan circles, and writes to ``--out``:

- ``cmb_tod.nc``: the TODs, their pairwise differences and the pointings;
- ``cmb_rms.json``: rms table with package version, seed, spectrum and scenario text;
- ``fig8_elliptical_minus_circular.png`` etc.: the differences, as the paper's Figs. 8-10.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from beaminfer.errors import ScenarioError
from beaminfer.formats.files import refuse_existing, sha256_file, write_atomic, write_json_atomic

BEAM_NAMES = ("realistic", "elliptical", "circular")
PAPER_RMS_UK = {"elliptical-circular": 4.1, "circular-realistic": 4.7, "elliptical-realistic": 1.7}
FIGURE_NAMES = {
    ("elliptical", "circular"): "fig8_elliptical_minus_circular.png",
    ("circular", "realistic"): "fig9_circular_minus_realistic.png",
    ("elliptical", "realistic"): "fig10_elliptical_minus_realistic.png",
}

_TOP_KEYS = {
    "seed": int,
    "cl_file": str,
    "cl_kind": str,
    "cl_unit": str,
    "cl_column": int,
    "lmax": int,
    "mmax": int,
    "nthreads": int,
    "epsilon": float,
    "scan": dict,
    "circular": dict,
    "elliptical": dict,
    "realistic": dict,
}
_SCAN_KEYS = {
    "alpha_deg": float,
    "n_circles": int,
    "spin_step_arcmin": float,
    "sample_step_arcmin": float,
    "lon0_deg": float,
}
_GAUSS_KEYS = {"sigma_arcmin": float, "r": float, "eps_deg": float, "x0": float, "y0": float}
_REALISTIC_KEYS = {
    "kind": str,
    **_GAUSS_KEYS,
    "lobe_amplitude": float,
    "lobe_offset_sigma": float,
    "lobe_width_sigma": float,
    "grid_file": str,
}


def _typed(where: str, table: dict, spec: dict) -> dict:
    out = {}
    for key, value in table.items():
        if key not in spec:
            raise ScenarioError(f"unknown key {where}.{key} (known: {', '.join(sorted(spec))})")
        kind = spec[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) or not isinstance(value, kind):
            raise ScenarioError(
                f"{where}.{key} must be of type {kind.__name__}, "
                f"got {type(value).__name__} {value!r}"
            )
        if kind is float and not math.isfinite(value):
            raise ScenarioError(f"{where}.{key} must be finite, got {value!r}")
        out[key] = value
    return out


def read_cmb_config(path: str | Path) -> tuple[dict, str]:
    """The validated ``[cmb]`` table of a scenario TOML and the file's text.

    Other tables of the scenario are left to their own readers.
    """
    from beaminfer.config.scenario import read_extension_table

    p = Path(path)
    raw, text = read_extension_table(p, "cmb")
    cfg = _typed("cmb", raw, _TOP_KEYS)
    cfg["scan"] = _typed("cmb.scan", cfg.get("scan", {}), _SCAN_KEYS)
    for name in ("circular", "elliptical"):
        cfg[name] = _typed(f"cmb.{name}", cfg.get(name, {}), _GAUSS_KEYS)
    if "r" in cfg["circular"] or "eps_deg" in cfg["circular"]:
        raise ScenarioError("cmb.circular takes sigma_arcmin, x0, y0 only (no r, eps_deg)")
    cfg["realistic"] = _typed("cmb.realistic", cfg.get("realistic", {}), _REALISTIC_KEYS)
    kind = cfg["realistic"].get("kind", "standin")
    if kind not in ("standin", "physical_optics"):
        raise ScenarioError(
            f"cmb.realistic.kind = {kind!r}: choose 'physical_optics' (with grid_file, a "
            "physical-optics TOML) or 'standin'"
        )
    if kind == "physical_optics":
        gf = cfg["realistic"].get("grid_file")
        if not gf:
            raise ScenarioError("cmb.realistic.grid_file is required for kind = 'physical_optics'")
        if not Path(gf).is_absolute():
            cfg["realistic"]["grid_file"] = str((p.parent / gf).resolve())
    if "cl_file" in cfg and not Path(cfg["cl_file"]).is_absolute():
        cfg["cl_file"] = str((p.parent / cfg["cl_file"]).resolve())
    return cfg, text


def read_fits(path: str | Path) -> dict:
    """Fitted Gaussians from a JSON file: {"circular": {...}, "elliptical": {...}}.

    Each object takes the keys of the ``[cmb.circular]`` / ``[cmb.elliptical]``
    tables (sigma_arcmin, r, eps_deg, x0, y0); missing ones keep their values.
    """
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"fit file not found: {p}")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"fit file {p} is not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ScenarioError(f"fit file {p} must hold a JSON object")
    out = {}
    for name, table in doc.items():
        if name not in ("circular", "elliptical"):
            raise ScenarioError(f"fit file {p}: unknown entry {name!r} (circular, elliptical)")
        if not isinstance(table, dict):
            raise ScenarioError(f"fit file {p}: {name!r} must be an object")
        out[name] = _typed(f"{p.name}:{name}", table, _GAUSS_KEYS)
    return out


def physical_optics_offaxis(rc: dict):
    """The physical-optics grid beam (issue 6) as the study's realistic :class:`OffAxisBeam`.

    The grid is centred on the scenario's (x0, y0) (default: its own ``x_star``, ``y_star``
    keys, else the Table 2 elliptical fit's centre).
    """
    from beaminfer.instrument.physical_optics import load_physical_optics, physical_optics_beam
    from beaminfer.science.cmb.study import TABLE2_ELLIPTICAL, OffAxisBeam

    gb = physical_optics_beam(load_physical_optics(rc["grid_file"]))
    half = float(min(abs(gb.u_rad[0]), abs(gb.u_rad[-1]), abs(gb.v_rad[0]), abs(gb.v_rad[-1])))
    return OffAxisBeam(
        name="realistic",
        response=gb.response_offset,
        x0=float(rc.get("x0", TABLE2_ELLIPTICAL["x0"])),
        y0=float(rc.get("y0", TABLE2_ELLIPTICAL["y0"])),
        theta_max_rad=half,
        params={"kind": "physical_optics", "grid_file": rc["grid_file"]},
        description=f"physical-optics beam from {Path(rc['grid_file']).name} "
        f"(grid {gb.u_rad.size}x{gb.v_rad.size})",
    )


def build_beams(cfg: dict, names) -> dict:
    """:class:`OffAxisBeam` objects for ``names`` from the config (Table 2 defaults)."""
    from beaminfer.science.cmb.study import (
        TABLE2_CIRCULAR,
        TABLE2_ELLIPTICAL,
        gaussian_beam,
        standin_realistic_beam,
    )

    beams = {}
    for name in names:
        if name == "circular":
            beams[name] = gaussian_beam(name, **{**TABLE2_CIRCULAR, **cfg["circular"]})
        elif name == "elliptical":
            beams[name] = gaussian_beam(name, **{**TABLE2_ELLIPTICAL, **cfg["elliptical"]})
        elif cfg["realistic"].get("kind") == "physical_optics":
            beams[name] = physical_optics_offaxis(cfg["realistic"])
        else:
            rc = {k: v for k, v in cfg["realistic"].items() if k != "kind"}
            rename = {"lobe_amplitude": "amplitude", "lobe_offset_sigma": "offset_sigma"}
            rename["lobe_width_sigma"] = "width_sigma"
            beams[name] = standin_realistic_beam(**{rename.get(k, k): v for k, v in rc.items()})
    return beams


def _plot(path: Path, a: str, b: str, diff, circle, rms_uk: float) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 3.2), layout="constrained")
    ax = fig.add_subplot()
    idx = np.arange(diff.size)
    for k in np.unique(circle):
        sel = circle == k
        ax.plot(idx[sel], diff[sel], lw=0.6, label=f"circle {k + 1}")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("sample (three scan circles in sequence)")
    ax.set_ylabel(r"$\Delta T$ [$\mu$K]")
    ax.set_title(f"TOD({a}) - TOD({b}): rms {rms_uk:.2f} $\\mu$K", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")

    def writer(tmp):
        fig.savefig(tmp, format="png", dpi=120)

    write_atomic(path, writer)


def add_parser(subparsers) -> None:
    """Register ``cmb-tod``."""
    p = subparsers.add_parser(
        "cmb-tod",
        help="convolve a CMB sky with several beams along scan circles (paper Sect. 3.3)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML (its [cmb] table is read)")
    p.add_argument(
        "--beams",
        default="realistic,elliptical,circular",
        help="comma-separated beams among realistic, elliptical, circular",
    )
    p.add_argument("--circles", type=int, default=None, help="number of scan circles (3)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--fits", default=None, help="JSON with fitted circular/elliptical Gaussians")
    p.add_argument("--seed", type=int, default=None, help="sky seed (overrides cmb.seed)")
    p.add_argument("--lmax", type=int, default=None, help="band limit (overrides cmb.lmax)")
    p.add_argument("--mmax", type=int, default=None, help="beam azimuthal order (cmb.mmax)")
    p.add_argument("--nthreads", type=int, default=None, help="threads (cmb.nthreads)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run ``cmb-tod``; returns the exit status."""
    import xarray as xr

    from beaminfer import __version__
    from beaminfer.science.cmb.convolve import beam_pointing
    from beaminfer.science.cmb.scan import scan_circles
    from beaminfer.science.cmb.spectrum import default_cl_path, load_cl
    from beaminfer.science.cmb.study import difference_pairs, run_study

    cfg, text = read_cmb_config(args.scenario)
    names = [n.strip() for n in args.beams.split(",") if n.strip()]
    bad = [n for n in names if n not in BEAM_NAMES]
    if bad or not names or len(set(names)) != len(names):
        raise ScenarioError(
            f"--beams {args.beams!r}: give distinct names among {', '.join(BEAM_NAMES)}"
        )
    if args.fits is not None:
        for name, table in read_fits(args.fits).items():
            cfg[name] = {**cfg[name], **table}
    scan_cfg = dict(cfg["scan"])
    if args.circles is not None:
        scan_cfg["n_circles"] = args.circles
    seed = args.seed if args.seed is not None else cfg.get("seed", 1234)
    lmax = args.lmax if args.lmax is not None else cfg.get("lmax", 1200)
    mmax = args.mmax if args.mmax is not None else cfg.get("mmax", 8)
    nthreads = args.nthreads if args.nthreads is not None else cfg.get("nthreads", 2)

    out = Path(args.out)
    pairs = difference_pairs(names)
    fig_paths = {pr: out / FIGURE_NAMES.get(pr, f"diff_{pr[0]}_minus_{pr[1]}.png") for pr in pairs}
    products = [out / "cmb_tod.nc", out / "cmb_rms.json", *fig_paths.values()]
    refuse_existing(products, args.force)

    cl_path = Path(cfg["cl_file"]) if "cl_file" in cfg else default_cl_path()
    cl = load_cl(
        cl_path,
        column=cfg.get("cl_column", 1),
        kind=cfg.get("cl_kind", "cl"),
        unit=cfg.get("cl_unit", "uK"),
    )
    samples = scan_circles(**scan_cfg)
    beams = build_beams(cfg, names)
    res = run_study(
        cl,
        samples,
        beams,
        lmax=lmax,
        mmax=mmax,
        seed=seed,
        nthreads=nthreads,
        epsilon=cfg.get("epsilon", 1e-7),
    )

    data = {}
    dims = ("sample",)
    for name, tod in res.tods.items():
        data[f"tod_{name}"] = (dims, tod, {"units": "uK", "beam": beams[name].description})
        th, ph, ps = beam_pointing(
            samples.x_t, samples.y_t, samples.z_t, beams[name].x0, beams[name].y0
        )
        for key, val in (("theta", th), ("phi", ph), ("psi", ps)):
            data[f"{key}_{name}"] = (dims, val, {"units": "rad", "beam": name})
    for (a, b), d in res.differences.items():
        data[f"diff_{a}_minus_{b}"] = (dims, d, {"units": "uK"})
    ds = xr.Dataset(
        data,
        coords={
            "circle": (dims, samples.circle),
            "spin_phase_deg": (dims, samples.spin_phase_deg, {"units": "deg"}),
        },
        attrs={
            "title": "CMB TODs through several beams (Burigana et al. 2000, Sect. 3.3)",
            "beaminfer_version": __version__,
            "seed": int(seed),
            "lmax": int(lmax),
            "mmax": int(mmax),
            "cl_file": str(cl_path),
            "scenario_text": text,
            "pointing_convention": "ducc0 totalconvolve: R = Rz(phi) Ry(theta) Rz(psi), "
            "x_B = cos(psi) e_theta + sin(psi) e_phi",
        },
    )
    write_atomic(out / "cmb_tod.nc", lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))
    std = {f"{a}-{b}": float(np.std(d)) for (a, b), d in res.differences.items()}
    table = {
        "beaminfer_version": __version__,
        "seed": int(seed),
        "lmax": int(lmax),
        "mmax": int(mmax),
        "n_samples": samples.n_samples,
        "n_circles": int(samples.circle.max() + 1),
        "rms_uk": res.rms_uk,
        "std_uk": std,
        "tod_rms_uk": res.sky_rms_uk,
        "paper_rms_uk": {k: v for k, v in PAPER_RMS_UK.items() if k in res.rms_uk},
        "realistic_is_standin": "realistic" in names
        and cfg["realistic"].get("kind", "standin") == "standin",
        "beams": {n: {"description": b.description, "params": b.params} for n, b in beams.items()},
        "spectrum": {"file": str(cl_path), "sha256": sha256_file(cl_path)},
        "scan": scan_cfg,
        "timings_s": res.timings_s,
        "scenario_file": str(Path(args.scenario).resolve()),
        "scenario_text": text,
    }
    write_json_atomic(out / "cmb_rms.json", table)
    circle = samples.circle
    for (a, b), path in fig_paths.items():
        _plot(path, a, b, res.differences[(a, b)], circle, res.rms_uk[f"{a}-{b}"])
    for key, val in res.rms_uk.items():
        print(f"rms {key}: {val:.3f} uK")
    print(f"wrote {len(products)} files to {out}")
    return 0
