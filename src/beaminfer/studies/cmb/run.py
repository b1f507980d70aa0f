"""The CMB-convolution study from a scenario file to its products (``beaminfer cmb-tod``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from beaminfer.formats.files import refuse_existing
from beaminfer.studies.cmb.config import (
    BEAM_NAMES,
    check_beam_names,
    read_cmb_config,
    read_fits,
    with_fits,
)
from beaminfer.studies.cmb.spectrum import default_cl_path, load_cl


@dataclass(frozen=True)
class CmbProducts:
    """What :func:`run_cmb_study` wrote: the files and the rms of each difference (uK)."""

    paths: tuple[Path, ...]
    rms_uk: dict[str, float]


def run_cmb_study(
    config_path: str | Path,
    out_dir: str | Path,
    *,
    beams=BEAM_NAMES,
    circles: int | None = None,
    fits: str | Path | None = None,
    seed: int | None = None,
    lmax: int | None = None,
    mmax: int | None = None,
    nthreads: int | None = None,
    force: bool = False,
) -> CmbProducts:
    """Convolve one seeded CMB sky with each beam along the scan circles; write the products.

    Parameters
    ----------
    config_path : str or Path
        Scenario TOML; its ``[cmb]`` table is read (see :mod:`beaminfer.studies.cmb.config`).
    out_dir : str or Path
        Output folder: ``cmb_tod.nc``, ``cmb_rms.json`` and one figure per difference.
    beams : iterable of str
        Distinct names among "realistic", "elliptical", "circular".
    circles : int, optional
        Number of scan circles (overrides ``cmb.scan.n_circles``).
    fits : str or Path, optional
        JSON with fitted circular/elliptical Gaussians, merged over the table's.
    seed, lmax, mmax, nthreads : int, optional
        Override ``cmb.seed``, ``cmb.lmax``, ``cmb.mmax``, ``cmb.nthreads``.
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    CmbProducts
    """
    from beaminfer.studies.cmb.beams import build_beams
    from beaminfer.studies.cmb.output import output_paths, write_cmb_products
    from beaminfer.studies.cmb.scan import scan_circles
    from beaminfer.studies.cmb.study import run_study

    cfg, text = read_cmb_config(config_path)
    names = check_beam_names(beams)
    if fits is not None:
        cfg = with_fits(cfg, read_fits(fits))
    overrides = {"seed": seed, "lmax": lmax, "mmax": mmax, "nthreads": nthreads}
    cfg = dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
    if circles is not None:
        cfg = dataclasses.replace(cfg, scan=dataclasses.replace(cfg.scan, n_circles=circles))

    out = Path(out_dir)
    refuse_existing(output_paths(out, names), force)
    cl_path = Path(cfg.cl_file) if cfg.cl_file else default_cl_path()
    cl = load_cl(cl_path, column=cfg.cl_column, kind=cfg.cl_kind, unit=cfg.cl_unit)
    samples = scan_circles(**dataclasses.asdict(cfg.scan))
    offaxis = build_beams(cfg, names)
    res = run_study(
        cl,
        samples,
        offaxis,
        lmax=cfg.lmax,
        mmax=cfg.mmax,
        seed=cfg.seed,
        nthreads=cfg.nthreads,
        epsilon=cfg.epsilon,
    )
    paths = write_cmb_products(out, res, samples, offaxis, cfg, text, cl_path, Path(config_path))
    return CmbProducts(paths=tuple(paths), rms_uk=dict(res.rms_uk))
