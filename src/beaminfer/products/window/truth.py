"""The input beam's true window function, written beside a simulation's TODs.

Where a scenario's beam is known (an Eq. 1 Gaussian, a GRASP grid or a physical-optics
beam), its azimuthally symmetrised window B_l about the beam centroid is computed once
with :func:`~beaminfer.products.window.compute.beam_window` (the same definition the
posterior windows use: the Gaussian's closed form on the sky, the grid's transform) and
written as ``beam_window_true.fits`` (a FITS binary table, ``L``, ``BL``, ``BL2``, that
``healpy.read_cl`` reads) and ``beam_window_true.csv``. Both record the package version,
the scenario (name and SHA-256 of its text), the seed and the definition.

lmax: by default the multipole where the scenario's Gaussian approximation has
B_l^2 = :data:`TRUE_BL2_LEVEL` (1e-6, far below the posterior window's 1e-3 floor), so a
window computed later to any lmax a run uses finds its truth tabulated.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaminfer.beams.scenario import scenario_beam
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import atomic_group
from beaminfer.formats.names import header_text
from beaminfer.formats.provenance import sha256_text, version_record
from beaminfer.products.window.compute import beam_window, needed_lmax, sky_sigmas
from beaminfer.products.window.pipeline import CENTRE, DEFINITION

#: The files :func:`write_true_window` writes.
TRUE_WINDOW_NAMES = ("beam_window_true.fits", "beam_window_true.csv")
#: B_l^2 of the scenario's Gaussian at the default lmax.
TRUE_BL2_LEVEL = 1e-6
#: The largest default lmax (a 1 arcmin beam would ask for more than any use here).
TRUE_LMAX_CAP = 6000


def default_lmax(sc) -> int:
    """lmax where the scenario beam's Gaussian part reaches B_l^2 = :data:`TRUE_BL2_LEVEL`.

    Parameters
    ----------
    sc : Scenario
        Its ``beam.sigma_arcmin``, ``beam.r``, ``beam.eps_deg``, ``beam.x_star``,
        ``beam.y_star`` (for a grid beam: the Gaussian the scenario states beside it).

    Returns
    -------
    int
        At most :data:`TRUE_LMAX_CAP`.
    """
    b = sc.beam
    sp, sm = sky_sigmas(b.sigma_arcmin, b.r, b.eps_deg, b.x_star, b.y_star)
    return min(needed_lmax(float(sp), float(sm), level=TRUE_BL2_LEVEL), TRUE_LMAX_CAP)


def true_window(sc, lmax: int | None = None) -> tuple[np.ndarray, str]:
    """The scenario beam's B_l, l = 0 ... lmax (B_0 = 1), and a line saying what it is.

    Parameters
    ----------
    sc : Scenario
        A loaded scenario.
    lmax : int, optional
        Largest multipole; default :func:`default_lmax`.

    Returns
    -------
    tuple
        ``(bl, note)``.
    """
    lmax = default_lmax(sc) if lmax is None else int(lmax)
    beam = scenario_beam(sc)
    kind = "Gaussian beam (closed form)" if sc.beam.kind == "gaussian" else "grid beam (transform)"
    return np.asarray(beam_window(beam, lmax), dtype=np.float64), kind


def _header(sc, seed: int, lmax: int, note: str) -> list[str]:
    rec = version_record()
    return [
        f"beaminfer_version = {rec['beaminfer_version']}",
        f"scenario = {sc.name} sha256 = {sha256_text(sc.text)}",
        f"seed = {seed}",
        f"lmax = {lmax}",
        f"beam = {note}",
        f"definition = {DEFINITION}",
        f"centre = {CENTRE}",
    ]


def write_true_window(sc, out_dir, seed: int, lmax: int | None = None) -> list[Path]:
    """Write the input beam's true B_l into ``out_dir`` (both files or neither).

    Parameters
    ----------
    sc : Scenario
        The simulated scenario.
    out_dir : path-like
        The simulation's folder (it exists).
    seed : int
        The simulation's seed (recorded).
    lmax : int, optional
        Largest multipole; default :func:`default_lmax`.

    Returns
    -------
    list of Path
        :data:`TRUE_WINDOW_NAMES` in ``out_dir``.

    Raises
    ------
    BeamInferError
        The beam cannot be built (an unreadable grid file), or B_l is not finite.
    """
    from astropy.io import fits

    bl, note = true_window(sc, lmax)
    if not np.all(np.isfinite(bl)):
        raise BeamInferError(f"scenario {sc.name!r}: the input beam's window is not finite")
    lmax = bl.size - 1
    ell = np.arange(bl.size, dtype=np.int64)
    header = _header(sc, seed, lmax, note)
    hdu = fits.BinTableHDU.from_columns(
        [
            fits.Column(name="L", format="K", array=ell),
            fits.Column(name="BL", format="D", array=bl),
            fits.Column(name="BL2", format="D", array=bl**2),
        ],
        name="BEAM_WINDOW_TRUE",
    )
    for line in header:
        hdu.header["COMMENT"] = header_text(line)  # a non-ASCII name: escaped
    hdu.header["LMAX"] = (lmax, "largest multipole")
    hdu.header["SEED"] = (int(seed), "simulation seed")
    text = "".join(f"# {line}\n" for line in header) + "l,bl,bl2\n"
    text += "".join(f"{i},{b:.12e},{b * b:.12e}\n" for i, b in zip(ell, bl, strict=True))
    out = Path(out_dir)
    paths = [out / name for name in TRUE_WINDOW_NAMES]
    with atomic_group(paths, force=True) as tmps:
        hdu.writeto(tmps[0], overwrite=True)
        tmps[1].write_text(text)
    return paths
