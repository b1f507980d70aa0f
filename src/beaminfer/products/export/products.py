"""``beaminfer export``: the beam as b_lm, maps and an instrument-database record.

From a run directory (its ``window.json`` names the posterior, its checksum and lmax) or
posterior files, writes into ``OUT`` (default ``RUN_DIR/export``):

- ``blm_mean.fits``: b_lm of the posterior-mean beam, healpy alm layout (one HDU);
- ``blm_draws.fits``: b_lm of N posterior draws, one HDU each (``healpy.read_alm(path,
  hdu=k)``, k = 1 ... N; ``DRAWIDX`` the draw's index in the pooled chains);
- ``beam_map_healpix.fits``: the posterior-mean beam on a cut-sky HEALPix grid about the
  beam axis at the north pole (``healpy.read_map(path, partial=True)``), sr^-1;
- ``beam_map.grd``: the same beam as a GRASP uv grid (direction-cosine offsets from the
  centroid, F1 = sqrt(power), peak 1), as :meth:`GridBeam.to_grasp` writes it;
- ``beam_record.json``: FWHM, ellipticity, psi in beaminfer's and litebird_sim's
  conventions, solid angle and centroid with posterior mean, sd, 68/95 % intervals; the
  conventions of every file; the inputs and their SHA-256.

See ``docs/pipelines.md``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.formats.beam_files import write_alm_fits, write_partial_healpix
from beaminfer.formats.files import refuse_existing, sha256_file, write_json_atomic
from beaminfer.formats.names import header_text
from beaminfer.formats.provenance import version_record
from beaminfer.instrument.grid_beam import GridBeam
from beaminfer.products.export.compute import (
    MEAN_DRAWS,
    ExportError,
    beam_model_on_plane,
    beam_model_on_sphere,
    beam_record,
    choose_mmax,
    default_nside,
    draw_blms,
    map_radius,
    mean_blm,
    mean_index,
    sky_beams,
)
from beaminfer.products.window.compute import check_lmax
from beaminfer.products.window.read import read_window_draws

#: What ``export`` writes, in order.
EXPORT_NAMES = (
    "blm_mean.fits",
    "blm_draws.fits",
    "beam_map_healpix.fits",
    "beam_map.grd",
    "beam_record.json",
)
#: Posterior draws whose b_lm are written, by default.
N_DRAWS = 100
#: The conventions every export states.
CONVENTIONS = {
    "blm": "healpy alm layout: one table per b_lm, INDEX = l^2 + l + m + 1, REAL, IMAG; "
    "m >= 0 (b_l,-m = (-1)^m conj b_lm); healpy.read_alm gives healpy's (lmax, mmax) "
    "ordering m (2 lmax + 1 - m) / 2 + l; intensity only (POLAR = F)",
    "normalisation": "b_00 = 1/sqrt(4 pi): the beam has unit integral over the sphere; "
    "B_l = sqrt(4 pi / (2l + 1)) b_l0, B_0 = 1; pixel window not included",
    "frame": "beam frame: z_B the beam axis (the posterior-mean centroid), x_B = x_T "
    "projected there, y_B = z_B x x_B; theta, phi from z_B and from x_B towards y_B; "
    "psi = 0 is x_B (no rotation applied): litebird_sim's psi_ell_rad is the record's "
    "psi_rad",
    "beam": "the mean of the draws' unit-integral beams (Eq. 1, or Gauss-Hermite with each "
    "draw's centroid on the beam axis), each centred on the beam axis (the centroid's "
    "spread is the pointing's, in the record); main beam only, no sidelobe fraction",
    "harmonics": "small-angle closed form (Planck LevelS gaussbeampol, litebird_sim "
    "gauss_beam_to_alm): the m = 0 part of each draw is its window.fits B_l exactly; "
    "it differs from the exact transform of the direction-cosine beam by < 3e-5 in B_l; "
    "off axis the exact beam also has odd m (the projection's, 3e-4 of the largest "
    "|b_lm| for the paper's Table 2 beam), left out here",
    "harmonics_gauss_hermite": "the same flat-sky transform done numerically: azimuthal "
    "harmonics of the beam on a polar grid about each draw's centroid, Hankel-transformed "
    "with J_m at L = sqrt(l(l+1)) (odd m included); its m = 0 part is the draw's "
    "window.fits B_l; with every a_ij = 0 it is the closed form",
    "mean_vs_median": "B_l of blm_mean is the mean of the draws' B_l; window.fits "
    "TEMPERATURE is their median",
}


def _window_summary(run_dir: Path) -> dict:
    path = run_dir / "window.json"
    if not path.is_file():
        raise ExportError(
            f"{run_dir}: no window.json (not a finished run directory?): run the window "
            "step first, or pass --posterior"
        )
    try:
        return json.loads(path.read_text())
    except ValueError as exc:
        raise ExportError(f"{path}: not JSON ({exc})") from None


def run_inputs(run_dir) -> tuple[list[Path], int]:
    """The posterior files and lmax of a run directory's window (``window.json``).

    Parameters
    ----------
    run_dir : path-like
        A run directory (``beaminfer run``).

    Returns
    -------
    tuple
        (posterior paths, lmax). A path recorded elsewhere that is missing is looked for in
        ``run_dir`` by name; its SHA-256 must match the window's record.

    Raises
    ------
    ExportError
        No ``window.json``, a posterior missing or changed since the window, or several
        posteriors of different models (an envelope: pass one with ``posterior=``).
    """
    run_dir = Path(run_dir)
    js = _window_summary(run_dir)
    paths = []
    for rec in js.get("inputs", []):
        p = Path(rec["path"])
        if not p.is_file():
            p = run_dir / p.name
        if not p.is_file():
            raise ExportError(f"{run_dir}: the window's posterior {rec['path']} is missing")
        if rec.get("sha256") and sha256_file(p) != rec["sha256"]:
            raise ExportError(f"{p}: changed since window.json was written (SHA-256 differs)")
        paths.append(p)
    models = {str(rec.get("model", "")) for rec in js.get("inputs", [])}
    if not paths:
        raise ExportError(f"{run_dir}/window.json names no posterior")
    if len(models) > 1:
        raise ExportError(
            f"{run_dir}: the window is an envelope of {len(models)} models "
            f"({', '.join(sorted(models))}): pass one posterior with --posterior"
        )
    return paths, int(js["lmax"])


def _cards(draws, lmax: int, mmax: int, beams, inputs) -> list[tuple]:
    cards = [
        ("BEAMINF", __version__, "beaminfer version"),
        ("BEAMMOD", str(draws.inputs[0]["model"]), "beam model of the posterior"),
        ("NDRAWS", int(draws.n_draws), "posterior draws (pooled chains)"),
        ("PSI0", "x_B", "psi = 0 along x_B (x_T projected)"),
        ("BEAMX0", beams.x0, "beam axis: centroid x_T (direction cosine)"),
        ("BEAMY0", beams.y0, "beam axis: centroid y_T (direction cosine)"),
        ("PIXWIN", False, "pixel window not included"),
        ("SIDELOBE", False, "main beam only: no sidelobe fraction"),
        ("NINPUT", len(inputs), "posterior files"),
    ]
    for i, rec in enumerate(inputs, 1):
        cards.append((f"INP{i}", header_text(Path(rec["path"]).name), ""))
        cards.append((f"SHA{i}", rec["sha256"], ""))
    return cards


def _healpix_map(draws, beams, nside: int):
    import healpy as hp

    radius = map_radius(beams)
    pix = hp.query_disc(nside, (0.0, 0.0, 1.0), radius, inclusive=False)
    theta, phi = hp.pix2ang(nside, pix)
    return pix, beam_model_on_sphere(draws, beams, theta, phi)


def _grid_beam(draws, beams):
    """The GRASP grid beam and the most negative response it clipped (over the peak).

    A Gauss-Hermite series can dip below zero in the beam's outskirts; a GRASP field
    (F1 = sqrt(power)) cannot, so the grid holds max(beam, 0) and the record says how
    negative the model went.
    """
    half = map_radius(beams)
    step = 0.1 * float(np.min(beams.sigma_minus))
    lowest = [0.0]

    def power(u, v):
        values = beam_model_on_plane(draws, beams, u, v)
        lowest[0] = min(lowest[0], float(np.min(values)) / float(np.max(values)))
        return np.maximum(values, 0.0)

    grid = GridBeam.from_function(
        power,
        x_star=beams.x0,
        y_star=beams.y0,
        half_width_rad=half,
        step_rad=step,
        meta={"source": "beaminfer export: posterior-mean beam"},
    )
    return grid, lowest[0]


def export_products(
    out_dir,
    *,
    run_dir=None,
    posteriors=None,
    lmax: int | None = None,
    mmax: int | None = None,
    n_draws: int = N_DRAWS,
    mean_draws: int | None = MEAN_DRAWS,
    seed: int = 0,
    nside: int | None = None,
    force: bool = False,
) -> list[Path]:
    """Export the beam of a run (or of posterior files) for other pipelines.

    Parameters
    ----------
    out_dir : path-like
        Output folder (made if missing).
    run_dir : path-like, optional
        A run directory: its ``window.json`` gives the posterior and lmax.
    posteriors : sequence of path-like, optional
        Posterior files of one fit instead (pooled); then ``lmax`` is required.
    lmax : int, optional
        Band limit of the b_lm (default: the run window's).
    mmax : int, optional
        Largest m (default: where every |b_lm| beyond falls below 1e-6 of the largest
        |b_l0|, :func:`beaminfer.beams.harmonics.gaussian_mmax`; 0 for a circular beam).
    n_draws : int
        Posterior draws whose b_lm go into ``blm_draws.fits`` (chosen without
        replacement with ``seed``; all of them where fewer).
    mean_draws : int, optional
        The posterior-mean b_lm average this many draws, evenly thinned (None: all); the
        record gives the Monte Carlo standard error of its B_l.
    seed : int
        Seed of that choice.
    nside : int, optional
        HEALPix resolution of the beam map (default: pixels <= FWHM / 10).
    force : bool
        Overwrite existing outputs (refused before any work otherwise).

    Returns
    -------
    list of Path
        :data:`EXPORT_NAMES` in ``out_dir``.

    Raises
    ------
    BeamInferError
        Bad options, an unusable run or posterior, existing
        outputs without ``force``. Nothing is written then.
    """
    if (run_dir is None) == (posteriors is None):
        raise ExportError("give a run directory or posterior files (one of them)")
    if posteriors is None:
        posteriors, run_lmax = run_inputs(run_dir)
        lmax = run_lmax if lmax is None else lmax
    elif lmax is None:
        raise ExportError("lmax is required with posterior files (no window.json to take it)")
    lmax = check_lmax(lmax)
    if isinstance(n_draws, bool) or not isinstance(n_draws, int) or n_draws < 1:
        raise ExportError(f"the number of draws must be an integer >= 1, got {n_draws!r}")
    if nside is not None and (not isinstance(nside, int) or nside < 1 or nside & (nside - 1)):
        raise ExportError(f"nside must be a power of 2, got {nside!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ExportError(f"--out: not a folder: {out}")
    refuse_existing([out / name for name in EXPORT_NAMES], force)

    draws = read_window_draws([str(p) for p in posteriors])
    beams = sky_beams(draws)
    mmax = choose_mmax(beams, lmax, mmax)
    nside = default_nside(beams) if nside is None else nside
    rng = np.random.default_rng(seed)
    k = min(n_draws, beams.n)
    index = np.sort(rng.choice(beams.n, size=k, replace=False))
    used = mean_index(beams.n, mean_draws)
    blm_mean, se_bl = mean_blm(beams, lmax, mmax, used)
    blm_k = draw_blms(beams, index, lmax, mmax)
    pix, values = _healpix_map(draws, beams, nside)
    grid, clipped = _grid_beam(draws, beams)
    record = beam_record(draws, beams)

    inputs = [{"path": r["path"], "sha256": r["sha256"], "model": r["model"]} for r in draws.inputs]
    cards = _cards(draws, lmax, mmax, beams, inputs)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / name for name in EXPORT_NAMES]
    write_alm_fits(
        paths[0],
        [blm_mean],
        lmax,
        mmax,
        [
            *cards,
            ("BLMBEAM", "posterior mean", "mean of the draws' b_lm"),
            ("NMEAN", int(used.size), "draws averaged (evenly thinned)"),
        ],
        ["BLM_MEAN"],
        force=force,
    )
    write_alm_fits(
        paths[1],
        list(blm_k),
        lmax,
        mmax,
        [*cards, ("SEED", int(seed), "seed of the choice of draws")],
        hdu_cards=[[("DRAWIDX", int(i), "index of the draw in the pooled chains")] for i in index],
        force=force,
    )
    write_partial_healpix(
        paths[2],
        nside,
        pix,
        values,
        [
            *cards,
            ("BUNIT", "sr^-1", "beam of unit integral over the sphere"),
            ("RADIUS", math.degrees(map_radius(beams)), "disc radius about the beam axis, deg"),
        ],
        force=force,
    )
    grid.to_grasp(
        paths[3],
        header=(
            "posterior-mean beam (beaminfer export): power, peak 1, uv offsets from the centroid",
            f"model = {draws.inputs[0]['model']}; n_draws = {draws.n_draws}",
            *(
                f"input = {header_text(Path(r['path']).name)} sha256 = {r['sha256']}"
                for r in inputs
            ),
        ),
        force=force,
    )
    summary = {
        **version_record(),
        "product": "beam export",
        "inputs": inputs,
        "lmax": lmax,
        "mmax": mmax,
        "nside": nside,
        "n_draws_blm": int(k),
        "draw_index": [int(i) for i in index],
        "seed": int(seed),
        "beam_axis": {"x_star": beams.x0, "y_star": beams.y0},
        "mean_blm": {
            "n_draws_averaged": int(used.size),
            "bl_mc_standard_error_max": float(np.max(se_bl)),
            "bl": _bl_m0(blm_mean, lmax).tolist(),
        },
        "grasp_clipped_min_of_peak": clipped,
        "conventions": CONVENTIONS,
        "files": {p.name: p.name for p in paths},
        **record,
    }
    write_json_atomic(paths[4], summary, force=force)
    return paths


def _bl_m0(blm: np.ndarray, lmax: int) -> np.ndarray:
    ell = np.arange(lmax + 1)
    return blm[: lmax + 1].real * np.sqrt(4.0 * np.pi / (2 * ell + 1))
