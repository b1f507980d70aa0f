"""``noise_<tod stem>.json``: the noise estimate of one TOD, where fit and sample read it.

The file lies in the output folder (by default the TOD's own folder, so that it sits
beside ``<stem>.nc``) and holds the format name and version, the input TOD's path and
SHA-256, the selection settings, the likelihood used, the estimates with 1-sd errors
and, for a simulated TOD, the true values.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import refuse_existing, sha256_file, write_json_atomic
from beaminfer.formats.products import read_json
from beaminfer.formats.provenance import version_record
from beaminfer.products.noise.compute import NoiseEstimate
from beaminfer.products.noise.read import NoiseBlocks

FORMAT_NAME = "beaminfer-noise-estimate"
FORMAT_VERSION = 1
LIKELIHOOD = (
    "block-composite Gaussian: ring-averaged (ring mode) or raw (every-circle mode) "
    "white + sum-of-OU 1/f covariance, per-block offset marginalised (docs/noise.md)"
)
#: TOD attributes copied as the truth, when present.
TRUTH_ATTRS = ("noise_sigma_mk", "noise_white_raw_mk", "f_knee_hz", "noise_slope")


def noise_path(tod_path, out_dir=None) -> Path:
    """``<out_dir or the TOD's folder>/noise_<tod stem>.json``.

    Parameters
    ----------
    tod_path : path-like
        The TOD file.
    out_dir : path-like, optional
        The folder; default the TOD's own.

    Returns
    -------
    Path
        Where the estimate of that TOD lies.
    """
    tod_path = Path(tod_path)
    folder = Path(out_dir) if out_dir is not None else tod_path.parent
    return folder / f"noise_{tod_path.stem}.json"


def write_noise(
    tod_path, attrs, blocks: NoiseBlocks, est: NoiseEstimate, out_dir=None, force=False
) -> Path:
    """Write the estimate of one TOD (atomically); returns its path.

    Parameters
    ----------
    tod_path : path-like
        The TOD the estimate is of.
    attrs : dict
        The TOD's attributes (for the true values of a simulation).
    blocks : NoiseBlocks
        The data used.
    est : NoiseEstimate
        The estimate.
    out_dir : path-like, optional
        The folder (default the TOD's).
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        The file written.
    """
    path = noise_path(tod_path, out_dir)
    refuse_existing([path], force)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        **version_record(),
        "inputs": [{"path": str(tod_path), "sha256": sha256_file(tod_path)}],
        "selection": {
            "radius_rad": blocks.radius_rad,
            "n_rings": blocks.n_rings,
            "block_samples": int(blocks.time_s.size),
            "n_circles_averaged": blocks.n_circles,
            "spin_period_s": blocks.period_s,
            "sample_rate_hz": blocks.sample_rate_hz,
            "f_min_hz": blocks.f_min_hz,
        },
        "likelihood": LIKELIHOOD,
        "estimate": dataclasses.asdict(est),
        "truth": {k: attrs[k] for k in TRUTH_ATTRS if k in attrs},
    }
    return write_json_atomic(path, doc, force=True)


def read_noise(path) -> dict:
    """Read a ``noise_<stem>.json`` file, checking its format and version.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    dict
        Its content.

    Raises
    ------
    BeamInferError
        When it is not a noise estimate of this format version.
    """
    doc = read_json(path)
    if doc.get("format") != FORMAT_NAME or doc.get("version") != FORMAT_VERSION:
        raise BeamInferError(f"{path}: not a {FORMAT_NAME} file of version {FORMAT_VERSION}")
    return doc


def make_noise(tods, out_dir=None, *, radius_arcmin=None, force=False, n_phase=48):
    """Estimate the noise of each TOD and write its ``noise_<stem>.json``.

    Parameters
    ----------
    tods : sequence of path-like
        TOD files.
    out_dir : path-like, optional
        Output folder (default: each TOD's own folder).
    radius_arcmin : float, optional
        Off-beam radius from the nominal beam centre (arcmin); default 6 sigma_+ of a
        simulated Gaussian beam (required for other TODs).
    force : bool
        Overwrite existing files.
    n_phase : int
        Most consecutive spin phases per circle used.

    Returns
    -------
    list of (Path, NoiseEstimate)
        The files written and their estimates.
    """
    import math

    from beaminfer.formats.tod import read_tod
    from beaminfer.products.noise.compute import estimate_noise
    from beaminfer.products.noise.read import off_beam_blocks

    if not tods:
        raise BeamInferError("no TOD file given")
    refuse_existing([noise_path(t, out_dir) for t in tods], force)
    radius = None if radius_arcmin is None else math.radians(radius_arcmin / 60.0)
    out = []
    for tod in tods:
        ds = read_tod(tod)
        blocks = off_beam_blocks(ds, radius, n_phase=n_phase)
        est = estimate_noise(blocks)
        out.append((write_noise(tod, dict(ds.attrs), blocks, est, out_dir, force=True), est))
    return out


def format_noise(path, est: NoiseEstimate) -> str:
    """One line per TOD: the estimates with their errors.

    Parameters
    ----------
    path : path-like
        The file written.
    est : NoiseEstimate
        Its estimate.

    Returns
    -------
    str
        A human-readable line.
    """
    return (
        f"{path}: sigma {est.sigma_mk:.5g} +- {est.sigma_err_mk:.2g} mK per sample, "
        f"f_knee {est.f_knee_hz:.4g} +- {est.f_knee_err_hz:.2g} Hz, "
        f"slope {est.slope:.3f} +- {est.slope_err:.3f} ({est.n_blocks} blocks)"
    )
