"""``noise_<tod stem>.json``: the noise estimate of one TOD, where fit and sample read it.

The file lies in the output folder (by default the TOD's own folder, so that it sits
beside ``<stem>.nc``) and holds the format name and version, the input TOD's path and
SHA-256, the selection settings, the likelihood used, the estimates with 1-sd errors
and, for a simulated TOD, the true values.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import refuse_existing, sha256_file, write_json_atomic
from beaminfer.formats.products import read_json
from beaminfer.formats.provenance import version_record
from beaminfer.formats.tod import read_tod
from beaminfer.products.noise.compute import NoiseEstimate, estimate_noise
from beaminfer.products.noise.read import default_radius_rad, off_beam_blocks
from beaminfer.products.noise.welch import welch_spectrum
from beaminfer.products.noise.whittle import whittle_fit

FORMAT_NAME = "beaminfer-noise-estimate"
FORMAT_VERSION = 1
LIKELIHOOD = {
    "block-composite": (
        "block-composite Gaussian: ring-averaged (ring mode) or raw (every-circle mode) "
        "white + sum-of-OU 1/f covariance, per-block offset marginalised (docs/noise.md)"
    ),
    "welch-whittle": (
        "Whittle likelihood of the Welch periodogram of the off-beam, unflagged runs "
        "(Hann-tapered chunks, the gaps not interpolated over), P(f) = P_w (1 + "
        "(f_knee/f)^slope) (docs/noise.md)"
    ),
}
#: ``make_noise``'s methods: the ring / every-circle blocks, the full-rate periodograms
METHODS = ("auto", "blocks", "welch")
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


def write_noise(tod_path, attrs, blocks, est: NoiseEstimate, out_dir=None, force=False) -> Path:
    """Write the estimate of one TOD (atomically); returns its path.

    Parameters
    ----------
    tod_path : path-like
        The TOD the estimate is of.
    attrs : dict
        The TOD's attributes (for the true values of a simulation).
    blocks : NoiseBlocks or WelchSpectrum
        The data used (its ``selection()`` is recorded).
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
        "selection": blocks.selection(),
        "likelihood": LIKELIHOOD[est.method],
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


def noise_method(attrs, method: str = "auto") -> str:
    """The estimate's method for a TOD: ``blocks`` or ``welch``.

    ``auto``: ``blocks`` for beaminfer's ring-mode TODs and its every-circle TODs (their
    blocks of consecutive circles see the lags across circles, which short in-patch
    arcs' periodograms do not), ``welch`` for any other full-rate TOD (imported data).

    Parameters
    ----------
    attrs : dict
        The TOD's attributes (``sampling``, ``phase_step_rad``).
    method : {"auto", "blocks", "welch"}
        The choice.

    Returns
    -------
    str
        ``"blocks"`` or ``"welch"``.
    """
    if method not in METHODS:
        raise BeamInferError(f"noise method must be one of {METHODS}, got {method!r}")
    if method != "auto":
        return method
    own = str(attrs.get("sampling", "")) in ("ring", "circle") and "phase_step_rad" in attrs
    return "blocks" if own else "welch"


def estimate_dataset(ds, radius_rad=None, *, method="auto", n_phase=48, prior_sigma_arcmin=None):
    """The noise estimate of one TOD Dataset: (the data used, the NoiseEstimate).

    Parameters
    ----------
    ds : xarray.Dataset
        The TOD.
    radius_rad : float, optional
        Off-beam radius (direction cosines); default
        :func:`~beaminfer.products.noise.read.default_radius_rad`.
    method : {"auto", "blocks", "welch"}
        See :func:`noise_method`.
    n_phase : int
        Blocks: most consecutive spin phases per circle used.
    prior_sigma_arcmin : float, optional
        For a TOD without a true beam: the priors' median sigma, for the default radius.

    Returns
    -------
    tuple
        ``(NoiseBlocks or WelchSpectrum, NoiseEstimate)``.
    """
    if radius_rad is None:
        radius_rad = default_radius_rad(ds.attrs, prior_sigma_arcmin)
    if noise_method(ds.attrs, method) == "blocks":
        blocks = off_beam_blocks(ds, radius_rad, n_phase=n_phase)
        return blocks, estimate_noise(blocks)
    spec = welch_spectrum(ds, radius_rad)
    return spec, whittle_fit(spec)


def make_noise(
    tods,
    out_dir=None,
    *,
    radius_arcmin=None,
    force=False,
    n_phase=48,
    method="auto",
    prior_sigma_arcmin=None,
):
    """Estimate the noise of each TOD and write its ``noise_<stem>.json``.

    Parameters
    ----------
    tods : sequence of path-like
        TOD files.
    out_dir : path-like, optional
        Output folder (default: each TOD's own folder).
    radius_arcmin : float, optional
        Off-beam radius from the nominal beam centre (arcmin); default 6 sigma_+ of a
        simulated Gaussian beam (required for other TODs unless ``prior_sigma_arcmin``).
    force : bool
        Overwrite existing files.
    n_phase : int
        Most consecutive spin phases per circle used (blocks).
    method : {"auto", "blocks", "welch"}
        See :func:`noise_method`.
    prior_sigma_arcmin : float, optional
        See :func:`estimate_dataset`.

    Returns
    -------
    list of (Path, NoiseEstimate)
        The files written and their estimates.
    """
    if not tods:
        raise BeamInferError("no TOD file given")
    refuse_existing([noise_path(t, out_dir) for t in tods], force)
    radius = None if radius_arcmin is None else math.radians(radius_arcmin / 60.0)
    out = []
    for tod in tods:
        ds = read_tod(tod)
        data, est = estimate_dataset(
            ds, radius, method=method, n_phase=n_phase, prior_sigma_arcmin=prior_sigma_arcmin
        )
        out.append((write_noise(tod, dict(ds.attrs), data, est, out_dir, force=True), est))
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
        f"slope {est.slope:.3f} +- {est.slope_err:.3f} ({est.n_blocks} "
        f"{'chunks, Welch-Whittle' if est.method == 'welch-whittle' else 'blocks'}; 1/f "
        f"{'detected' if est.f_knee_significant else 'not detected'})"
    )
