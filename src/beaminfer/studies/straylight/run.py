"""A straylight run from a scenario file to its products (``beaminfer straylight``)."""

from __future__ import annotations

import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from beaminfer.formats.files import refuse_existing
from beaminfer.studies.straylight.accumulate import TOTAL, simulate_straylight
from beaminfer.studies.straylight.output import (
    output_paths,
    summary_record,
    write_maps,
    write_summary,
)
from beaminfer.studies.straylight.pattern import directivity_dbi


@dataclass(frozen=True)
class StraylightProducts:
    """What :func:`run_straylight` wrote, and the figures it prints.

    Attributes
    ----------
    paths : tuple of Path
        The files written.
    summary : dict
        The document of ``summary.json``.
    wall_s : float
        Wall time of the simulation.
    """

    paths: tuple[Path, ...]
    summary: dict
    wall_s: float

    @property
    def strategy(self) -> str:
        """The scanning strategy: "simple" or "precessing"."""
        return self.summary["scan"]["strategy"]


def run_straylight(
    config_path: str | Path,
    out_dir: str | Path,
    *,
    nside: int | None = None,
    precession: bool | None = None,
    force: bool = False,
    progress: bool = True,
) -> StraylightProducts:
    """Simulate the straylight of a scenario's ``[straylight]`` table; write maps and summary.

    Parameters
    ----------
    config_path : str or Path
        Scenario TOML; its ``[straylight]`` table is read (absent: every default).
    out_dir : str or Path
        Output folder: a FITS map and a PNG per body and for the total, the hit map and
        ``summary.json``.
    nside : int, optional
        HEALPix nside (overrides ``straylight.nside``).
    precession : bool, optional
        Precess the spin axis (overrides ``straylight.precession``).
    force : bool
        Overwrite existing outputs.
    progress : bool
        Show a progress bar on stderr (when it is a terminal).

    Returns
    -------
    StraylightProducts
    """
    from beaminfer.studies.straylight.config import load_straylight

    cfg, text = load_straylight(config_path, nside=nside, precession=precession)
    out = Path(out_dir)
    names = [b.name for b in cfg.bodies] + [TOTAL]
    refuse_existing(output_paths(out, names), force)
    out.mkdir(parents=True, exist_ok=True)

    pattern = cfg.pattern
    t0 = time.perf_counter()
    norm = float(pattern.integral_4pi())
    norm_hp = float(pattern.integral_4pi("healpix"))
    scan = cfg.scan
    with tqdm(
        total=scan.n_rings,
        unit="ring",
        desc="straylight",
        file=sys.stderr,
        disable=None if progress else True,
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
    paths = write_maps(out, maps, names, scan)
    pattern_stats = {
        "integral_4pi_sr": norm,
        "integral_4pi_healpix_sr": norm_hp,
        "main_beam_fraction": float(pattern.main_beam_fraction()),
        "directivity_dbi": directivity_dbi(pattern.peak_gain(), norm),
    }
    performance = {
        "wall_s": wall,
        "samples_per_s": maps.n_samples / wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "n_workers": cfg.n_workers,
    }
    record = summary_record(
        cfg, text, Path(config_path), names, summary, pattern_stats, performance
    )
    paths.append(write_summary(out, record))
    return StraylightProducts(paths=tuple(paths), summary=record, wall_s=wall)
