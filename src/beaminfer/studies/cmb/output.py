"""The products of the CMB study: TOD netCDF, rms table (JSON) and difference figures.

Every file is written atomically through :mod:`beaminfer.formats.files`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from beaminfer.formats.files import sha256_file, write_atomic, write_json_atomic
from beaminfer.formats.provenance import version_attrs, version_record
from beaminfer.studies.cmb.convolve import beam_pointing
from beaminfer.studies.cmb.study import difference_pairs

TOD_NAME = "cmb_tod.nc"
RMS_NAME = "cmb_rms.json"
#: The paper's rms TOD differences (Sect. 3.3), uK.
PAPER_RMS_UK = {"elliptical-circular": 4.1, "circular-realistic": 4.7, "elliptical-realistic": 1.7}
#: Figure file of each difference pair, as the paper's Figs. 8-10.
FIGURE_NAMES = {
    ("elliptical", "circular"): "fig8_elliptical_minus_circular.png",
    ("circular", "realistic"): "fig9_circular_minus_realistic.png",
    ("elliptical", "realistic"): "fig10_elliptical_minus_realistic.png",
}


def figure_paths(out: Path, names) -> dict[tuple[str, str], Path]:
    """The figure of each difference pair of ``names`` in folder ``out``.

    Parameters
    ----------
    out : Path
        Output folder.
    names : iterable of str
        The beams.

    Returns
    -------
    dict
        (a, b) -> path of the figure of TOD(a) - TOD(b).
    """
    out = Path(out)
    return {
        pr: out / FIGURE_NAMES.get(pr, f"diff_{pr[0]}_minus_{pr[1]}.png")
        for pr in difference_pairs(names)
    }


def output_paths(out: Path, names) -> list[Path]:
    """Every file the study writes to ``out`` for the beams ``names``.

    Parameters
    ----------
    out : Path
        Output folder.
    names : iterable of str
        The beams.

    Returns
    -------
    list of Path
    """
    out = Path(out)
    return [out / TOD_NAME, out / RMS_NAME, *figure_paths(out, names).values()]


def tod_dataset(res, samples, beams, cfg, text: str, cl_path: Path):
    """The TODs, their differences and the pointings of every beam as an xarray Dataset.

    Parameters
    ----------
    res : StudyResult
        The study's result.
    samples : ScanSamples
        The scan samples.
    beams : dict
        Name -> OffAxisBeam.
    cfg : CmbConfig
        The configuration the study ran with.
    text : str
        The scenario text (stored as an attribute).
    cl_path : Path
        The spectrum file.

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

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
    return xr.Dataset(
        data,
        coords={
            "circle": (dims, samples.circle),
            "spin_phase_deg": (dims, samples.spin_phase_deg, {"units": "deg"}),
        },
        attrs={
            "title": "CMB TODs through several beams (Burigana et al. 2000, Sect. 3.3)",
            **version_attrs(),
            "seed": int(cfg.seed),
            "lmax": int(cfg.lmax),
            "mmax": int(cfg.mmax),
            "cl_file": str(cl_path),
            "scenario_text": text,
            "pointing_convention": "ducc0 totalconvolve: R = Rz(phi) Ry(theta) Rz(psi), "
            "x_B = cos(psi) e_theta + sin(psi) e_phi",
        },
    )


def rms_table(res, samples, beams, cfg, text: str, cl_path: Path, scenario: Path) -> dict:
    """The rms table: rms and std of each difference, the paper's values and provenance.

    Parameters
    ----------
    res : StudyResult
        The study's result.
    samples : ScanSamples
        The scan samples.
    beams : dict
        Name -> OffAxisBeam.
    cfg : CmbConfig
        The configuration the study ran with.
    text : str
        The scenario text.
    cl_path : Path
        The spectrum file (its SHA-256 is recorded).
    scenario : Path
        The scenario file.

    Returns
    -------
    dict
        The JSON document of ``cmb_rms.json``.
    """
    std = {f"{a}-{b}": float(np.std(d)) for (a, b), d in res.differences.items()}
    return {
        **version_record(),
        "seed": int(cfg.seed),
        "lmax": int(cfg.lmax),
        "mmax": int(cfg.mmax),
        "n_samples": samples.n_samples,
        "n_circles": int(samples.circle.max() + 1),
        "rms_uk": res.rms_uk,
        "std_uk": std,
        "tod_rms_uk": res.sky_rms_uk,
        "paper_rms_uk": {k: v for k, v in PAPER_RMS_UK.items() if k in res.rms_uk},
        "realistic_is_standin": "realistic" in beams and cfg.realistic_is_standin,
        "beams": {n: {"description": b.description, "params": b.params} for n, b in beams.items()},
        "spectrum": {"file": str(cl_path), "sha256": sha256_file(cl_path)},
        "scan": dataclasses.asdict(cfg.scan),
        "timings_s": res.timings_s,
        "scenario_file": str(Path(scenario).resolve()),
        "scenario_text": text,
    }


def plot_difference(path: Path, a: str, b: str, diff, circle, rms_uk: float) -> None:
    """Figure of TOD(a) - TOD(b) along the circles, written atomically to ``path``.

    Parameters
    ----------
    path : Path
        The PNG file.
    a, b : str
        The beams.
    diff : numpy.ndarray
        The difference, uK.
    circle : numpy.ndarray of int
        The circle of each sample.
    rms_uk : float
        Its rms, for the title.
    """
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


def write_cmb_products(
    out: Path, res, samples, beams, cfg, text: str, cl_path: Path, scenario: Path
) -> list[Path]:
    """Write the TOD netCDF, the rms table and one figure per difference to ``out``.

    Parameters
    ----------
    out : Path
        Output folder (the caller has refused existing outputs).
    res, samples, beams, cfg, text, cl_path, scenario
        As :func:`rms_table`.

    Returns
    -------
    list of Path
        The files written, as :func:`output_paths`.
    """
    out = Path(out)
    ds = tod_dataset(res, samples, beams, cfg, text, cl_path)
    write_atomic(out / TOD_NAME, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"))
    write_json_atomic(out / RMS_NAME, rms_table(res, samples, beams, cfg, text, cl_path, scenario))
    figs = figure_paths(out, beams)
    for (a, b), path in figs.items():
        plot_difference(path, a, b, res.differences[(a, b)], samples.circle, res.rms_uk[f"{a}-{b}"])
    return [out / TOD_NAME, out / RMS_NAME, *figs.values()]
