"""The products of a straylight run: HEALPix maps (FITS), Mollweide plots and the summary.

Every file is written atomically through :mod:`beaminfer.formats.files`.
"""

from __future__ import annotations

import datetime
import platform
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.formats.files import atomic_path, sha256_file, write_json_atomic
from beaminfer.formats.provenance import version_record

FITS_TEMPLATE = "straylight_{}.fits"
PNG_TEMPLATE = "straylight_{}.png"
SUMMARY_NAME = "summary.json"


def output_paths(out: Path, names) -> list[Path]:
    """Every file a run writes to ``out`` for the maps ``names`` (bodies and total).

    Parameters
    ----------
    out : Path
        Output folder.
    names : iterable of str
        The maps.

    Returns
    -------
    list of Path
    """
    out = Path(out)
    paths = [out / FITS_TEMPLATE.format(n) for n in names]
    paths += [out / PNG_TEMPLATE.format(n) for n in names]
    return paths + [out / "hits.fits", out / "hits.png", out / SUMMARY_NAME]


def write_map(path: Path, m: np.ndarray, unit: str, name: str, header) -> None:
    """A HEALPix map (RING, ecliptic) with ``header`` cards, written atomically.

    Parameters
    ----------
    path : Path
        The FITS file.
    m : numpy.ndarray
        The map.
    unit, name : str
        Its unit and column name.
    header : list of (str, object)
        Extra header cards.
    """
    import healpy as hp

    with atomic_path(path, force=True) as tmp:
        hp.write_map(
            str(tmp),
            m,
            nest=False,
            coord="E",
            column_names=[name.upper()],
            column_units=unit,
            extra_header=header,
            overwrite=True,
            dtype=m.dtype,
        )


def plot_map(path: Path, m: np.ndarray, title: str, unit: str, log: bool = False) -> None:
    """Mollweide view (ecliptic, longitude 0 at the centre, grey = unobserved), atomic.

    Parameters
    ----------
    path : Path
        The PNG file.
    m : numpy.ndarray
        The map (``healpy.UNSEEN`` where unobserved).
    title, unit : str
        Title and colour-bar label.
    log : bool
        Logarithmic colour scale (non-positive pixels shown as unobserved).
    """
    import healpy as hp
    import matplotlib
    from matplotlib.colors import ListedColormap, LogNorm
    from matplotlib.figure import Figure

    nside = hp.npix2nside(m.size)
    proj = hp.projector.MollweideProj(xsize=1200)
    img = proj.projmap(m, lambda x, y, z: hp.vec2pix(nside, x, y, z))
    outside = ~np.isfinite(img)
    unseen = ~outside & (img == hp.UNSEEN)
    if log:
        unseen |= ~outside & (img <= 0)
    fig = Figure(figsize=(9.0, 5.4))
    ax = fig.add_subplot()
    extent = proj.get_extent()
    grey = np.ma.masked_where(~unseen, np.zeros_like(img))
    ax.imshow(grey, origin="lower", extent=extent, cmap=ListedColormap(["0.8"]))
    data = np.ma.masked_where(outside | unseen, img)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=(1.0, 1.0, 1.0, 0.0))
    im = ax.imshow(data, origin="lower", extent=extent, cmap=cmap, norm=LogNorm() if log else None)
    ax.set_axis_off()
    ax.set_title(title)
    fig.colorbar(im, ax=ax, orientation="horizontal", fraction=0.05, pad=0.04, label=unit)
    with atomic_path(path, force=True) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def scan_strategy(scan) -> str:
    """The name of the scanning strategy of ``scan``: "precessing" or "simple"."""
    return "precessing" if scan.precession_deg > 0 else "simple"


def write_maps(out: Path, maps, names, scan) -> list[Path]:
    """The mean map of each of ``names`` and the hit map, as FITS and PNG, in ``out``.

    Parameters
    ----------
    out : Path
        Output folder.
    maps : StraylightMaps
        The accumulated maps.
    names : iterable of str
        The maps to write (bodies and total).
    scan : SimpleScan
        The scan (recorded in the FITS headers and the titles).

    Returns
    -------
    list of Path
        The files written.
    """
    import healpy as hp

    out = Path(out)
    strategy = scan_strategy(scan)
    header = [
        ("CREATOR", f"beaminfer {__version__}"),
        ("SCANSTRT", scan.start),
        ("SCANDAYS", scan.duration_days),
        ("ALPHA", scan.alpha_deg),
        ("PRECESS", scan.precession_deg),
    ]
    written = []
    for n in names:
        m = maps.mean_map(n)
        write_map(out / FITS_TEMPLATE.format(n), m, "K", n, header)
        shown = np.where(m == hp.UNSEEN, hp.UNSEEN, m * 1e6)
        title = f"straylight {n}, {strategy} scan, alpha {scan.alpha_deg:g} deg"
        plot_map(out / PNG_TEMPLATE.format(n), shown, title, "uK")
        written += [out / FITS_TEMPLATE.format(n), out / PNG_TEMPLATE.format(n)]
    hits = maps.hits.astype(np.int64)
    write_map(out / "hits.fits", hits, "samples", "hits", header)
    plot_map(out / "hits.png", hits.astype(float), f"hits, {strategy} scan", "samples", True)
    return [*written, out / "hits.fits", out / "hits.png"]


def summary_record(
    cfg, text: str, scenario: Path, names, summary: dict, pattern_stats: dict, performance: dict
) -> dict:
    """The JSON document of ``summary.json``: results, configuration and provenance.

    Parameters
    ----------
    cfg : StraylightConfig
        The configuration of the run.
    text : str
        The scenario text.
    scenario : Path
        The scenario file (its SHA-256 is recorded).
    names : iterable of str
        The maps written.
    summary : dict
        ``StraylightMaps.summary()``; its statistics in K get uK copies here.
    pattern_stats : dict
        Integrals, main-beam fraction and directivity of the pattern.
    performance : dict
        Wall time, samples per second, peak RSS, workers.

    Returns
    -------
    dict
    """
    scan = cfg.scan
    for entry in summary["maps"].values():
        for k in ("max_k", "min_k", "mean_k", "rms_k", "std_k", "tod_max_k"):
            v = entry[k]
            entry[k.replace("_k", "_uk")] = None if v is None else v * 1e6
    return {
        **version_record(),
        "command": "beaminfer straylight",
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(),
        "machine": f"{platform.node()} {platform.machine()} {platform.python_version()}",
        "scenario": {"path": str(scenario), "sha256": sha256_file(scenario), "text": text},
        "seeds": "none: the computation is deterministic",
        "scan": {
            "strategy": scan_strategy(scan),
            **{k: getattr(scan, k) for k in scan.__dataclass_fields__},
            "n_rings": scan.n_rings,
            "samples_per_ring": scan.n_per_ring,
        },
        "beam_center": [cfg.x_star, cfg.y_star],
        "bodies": [
            {"name": b.name, "radius_km": b.radius_km, "temperature_k": b.temperature_k}
            for b in cfg.bodies
        ],
        "pattern": {**cfg.pattern_description, **pattern_stats},
        "maps": {
            "files": {n: FITS_TEMPLATE.format(n) for n in names} | {"hits": "hits.fits"},
            "ordering": "RING",
            "coordsys": "E (barycentric mean ecliptic J2000), pixel = beam-axis direction",
            "unit": "K (antenna temperature, Eq. 2)",
        },
        "results": summary,
        "performance": performance,
    }


def write_summary(out: Path, record: dict) -> Path:
    """Write ``record`` to ``out/summary.json`` atomically; returns the path.

    Parameters
    ----------
    out : Path
        Output folder.
    record : dict
        As :func:`summary_record`.

    Returns
    -------
    Path
    """
    return write_json_atomic(Path(out) / SUMMARY_NAME, record)
