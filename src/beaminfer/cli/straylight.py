"""``beaminfer straylight SCENARIO.toml --nside 128 --out DIR``: Sun/Earth/Moon straylight maps."""

from __future__ import annotations

import argparse
import datetime
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

from beaminfer.formats.files import atomic_path, refuse_existing, sha256_file, write_json_atomic

FITS_TEMPLATE = "straylight_{}.fits"
PNG_TEMPLATE = "straylight_{}.png"


def add_parser(subparsers) -> None:
    """Register the ``straylight`` sub-command."""
    p = subparsers.add_parser(
        "straylight",
        help="straylight maps of the Sun, Earth and Moon through the far sidelobes (Sect. 4)",
        description=(
            "Simulate a year of observations through a full 4 pi pattern and write HEALPix "
            "maps (RING, ecliptic) of the averaged Sun, Earth, Moon and total straylight, "
            "a hit map, mollview plots and a JSON summary."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file (its [straylight] table is read)")
    p.add_argument("--nside", type=int, default=None, help="HEALPix nside (default 128)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument(
        "--precession",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="precess the spin axis about the anti-solar direction (default: the scenario's)",
    )
    p.set_defaults(func=run)


def _output_paths(out: Path, names) -> list[Path]:
    paths = [out / FITS_TEMPLATE.format(n) for n in names]
    paths += [out / PNG_TEMPLATE.format(n) for n in names]
    return paths + [out / "hits.fits", out / "hits.png", out / "summary.json"]


def _write_map(path: Path, m: np.ndarray, unit: str, name: str, force: bool, header) -> None:
    import healpy as hp

    with atomic_path(path, force=force) as tmp:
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


def _plot(path: Path, m: np.ndarray, title: str, unit: str, force: bool, log=False) -> None:
    """Mollweide view (ecliptic, longitude 0 at the centre, grey = unobserved), atomic."""
    import healpy as hp
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap, LogNorm

    nside = hp.npix2nside(m.size)
    proj = hp.projector.MollweideProj(xsize=1200)
    img = proj.projmap(m, lambda x, y, z: hp.vec2pix(nside, x, y, z))
    outside = ~np.isfinite(img)
    unseen = ~outside & (img == hp.UNSEEN)
    if log:
        unseen |= ~outside & (img <= 0)
    fig, ax = plt.subplots(figsize=(9.0, 5.4))
    try:
        extent = proj.get_extent()
        grey = np.ma.masked_where(~unseen, np.zeros_like(img))
        ax.imshow(grey, origin="lower", extent=extent, cmap=ListedColormap(["0.8"]))
        data = np.ma.masked_where(outside | unseen, img)
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad=(1.0, 1.0, 1.0, 0.0))
        im = ax.imshow(
            data, origin="lower", extent=extent, cmap=cmap, norm=LogNorm() if log else None
        )
        ax.set_axis_off()
        ax.set_title(title)
        fig.colorbar(im, ax=ax, orientation="horizontal", fraction=0.05, pad=0.04, label=unit)
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
    finally:
        plt.close(fig)


def run(args) -> int:
    """Run the straylight simulation described by ``args`` (see :func:`add_parser`)."""
    import healpy as hp
    from tqdm import tqdm

    from beaminfer import __version__
    from beaminfer.science.straylight.accumulate import TOTAL, simulate_straylight
    from beaminfer.science.straylight.config import load_straylight
    from beaminfer.science.straylight.pattern import directivity_dbi

    cfg, text = load_straylight(args.scenario, nside=args.nside, precession=args.precession)
    out = Path(args.out)
    names = [b.name for b in cfg.bodies] + [TOTAL]
    refuse_existing(_output_paths(out, names), args.force)
    out.mkdir(parents=True, exist_ok=True)

    pattern = cfg.pattern
    t0 = time.perf_counter()
    norm = float(pattern.integral_4pi())
    norm_hp = float(pattern.integral_4pi("healpix"))
    scan = cfg.scan
    with tqdm(
        total=scan.n_rings, unit="ring", desc="straylight", file=sys.stderr, disable=None
    ) as bar:
        maps = simulate_straylight(
            pattern,
            scan,
            cfg.bodies,
            nside=cfg.nside,
            x_star=cfg.x_star,
            y_star=cfg.y_star,
            block_rings=cfg.block_rings,
            n_workers=cfg.n_workers,
            norm_sr=norm,
            progress=bar.update,
        )
    wall = time.perf_counter() - t0
    summary = maps.summary()

    strategy = "precessing" if scan.precession_deg > 0 else "simple"
    header = [
        ("CREATOR", f"beaminfer {__version__}"),
        ("SCANSTRT", scan.start),
        ("SCANDAYS", scan.duration_days),
        ("ALPHA", scan.alpha_deg),
        ("PRECESS", scan.precession_deg),
    ]
    for n in names:
        m = maps.mean_map(n)
        _write_map(out / FITS_TEMPLATE.format(n), m, "K", n, True, header)
        shown = np.where(m == hp.UNSEEN, hp.UNSEEN, m * 1e6)
        title = f"straylight {n}, {strategy} scan, alpha {scan.alpha_deg:g} deg"
        _plot(out / PNG_TEMPLATE.format(n), shown, title, "uK", True)
    hits = maps.hits.astype(np.int64)
    _write_map(out / "hits.fits", hits, "samples", "hits", True, header)
    _plot(out / "hits.png", hits.astype(float), f"hits, {strategy} scan", "samples", True, True)

    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    for entry in summary["maps"].values():
        for k in ("max_k", "min_k", "mean_k", "rms_k", "std_k", "tod_max_k"):
            v = entry[k]
            entry[k.replace("_k", "_uk")] = None if v is None else v * 1e6
    record = {
        "beaminfer_version": __version__,
        "command": "beaminfer straylight",
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(),
        "machine": f"{platform.node()} {platform.machine()} {platform.python_version()}",
        "scenario": {
            "path": str(args.scenario),
            "sha256": sha256_file(args.scenario),
            "text": text,
        },
        "seeds": "none: the computation is deterministic",
        "scan": {
            "strategy": strategy,
            **{k: getattr(scan, k) for k in scan.__dataclass_fields__},
            "n_rings": scan.n_rings,
            "samples_per_ring": scan.n_per_ring,
        },
        "beam_center": [cfg.x_star, cfg.y_star],
        "bodies": [
            {"name": b.name, "radius_km": b.radius_km, "temperature_k": b.temperature_k}
            for b in cfg.bodies
        ],
        "pattern": {
            **cfg.pattern_description,
            "integral_4pi_sr": norm,
            "integral_4pi_healpix_sr": norm_hp,
            "main_beam_fraction": float(pattern.main_beam_fraction()),
            "directivity_dbi": directivity_dbi(pattern.peak_gain(), norm),
        },
        "maps": {
            "files": {n: FITS_TEMPLATE.format(n) for n in names} | {"hits": "hits.fits"},
            "ordering": "RING",
            "coordsys": "E (barycentric mean ecliptic J2000), pixel = beam-axis direction",
            "unit": "K (antenna temperature, Eq. 2)",
        },
        "results": summary,
        "performance": {
            "wall_s": wall,
            "samples_per_s": maps.n_samples / wall,
            "peak_rss_mb": rss_mb,
            "n_workers": cfg.n_workers,
        },
    }
    write_json_atomic(out / "summary.json", record)
    tot = summary["maps"][TOTAL]
    print(
        f"straylight ({strategy}): max {tot['max_uk']:.4g} uK, rms {tot['rms_uk']:.4g} uK "
        f"over {summary['observed_sky_fraction']:.3f} of the sky; {maps.n_samples} samples "
        f"in {wall:.1f} s; outputs in {out}"
    )
    return 0
