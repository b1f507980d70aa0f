"""Imported TODs of a campaign: one beaminfer netCDF TOD per detector and transit.

With a TOD folder (``beaminfer campaign --tods DIR``) the campaign reads, instead of
simulating, ``DIR/NAME/<planet>_<n>.nc`` for every detector NAME and every planet and
transit number of the scenario's ``[targets]`` (the names ``beaminfer simulate`` writes;
``beaminfer import-tod`` converts others' TODs into the format, docs/tod_format.md).
Each file is read by :func:`beaminfer.formats.tod.read_tod` (format, variables, data
checksum) and checked against its detector: its planet and transit number, and where the
file records them its radiometer name, its sample rate, its true beam centre (a
simulated TOD) and its nominal centre. Each problem is one
:class:`~beaminfer.errors.TODError` naming the file and the detector. The files' SHA-256
enter the detector's input hash, so a rerun redoes a detector whose files changed.

Nominal centres
---------------
A TOD's nominal beam centre (``x_star_nominal``, ``y_star_nominal``) is the point the
fit's centroid offsets dx, dy are measured from. It enters the compiled programs as a
constant (:func:`beaminfer.infer.programs.structure`), so TODs whose nominal centre is
their own detector's focal-plane position (what real pointing gives) would each need a
program of their own and could not be fitted or sampled in one batch. The centroid is
x* = x_nominal + dx (``beaminfer.infer.params.reported``), so moving the reference point
changes nothing but the offset's origin: :func:`rebase_nominal` sets every TOD's nominal
centre to the boresight :data:`NOMINAL_CENTRE` (as the simulated campaign TODs have it)
and keeps the file's values in ``x_star_nominal_tod``/``y_star_nominal_tod``. The
centroid prior stays centred on the detector's focal-plane position.
"""

from __future__ import annotations

import math
from pathlib import Path

from beaminfer.errors import TODError
from beaminfer.formats.files import sha256_file
from beaminfer.formats.tod import read_tod

#: The nominal beam centre (x*, y*) of every campaign TOD: the boresight. The centroid
#: prior is centred on each detector's focal-plane centre instead (detector_scenario), so
#: every detector's model shares one compiled structure (programs.structure).
NOMINAL_CENTRE = (0.0, 0.0)
#: Relative tolerance on a TOD's recorded sample rate against its detector's.
RATE_RTOL = 1e-6
#: A simulated TOD's true centre must be its detector's to this (direction cosines).
CENTRE_ATOL = 1e-9


def tod_paths(tod_dir, name: str, sc) -> list[Path]:
    """The TOD files of detector ``name``: ``tod_dir/name/<planet>_<n>.nc``, targets order."""
    base = Path(tod_dir) / name
    return [base / f"{p}_{k}.nc" for p in sc.targets.planets for k in sc.targets.transits]


def tod_hashes(tod_dir, name: str, sc) -> list[str]:
    """SHA-256 of each of the detector's TOD files (a missing one: TODError naming it)."""
    out = []
    for p in tod_paths(tod_dir, name, sc):
        if not p.is_file():
            raise TODError(f"detector {name}: TOD file not found: {p}")
        out.append(sha256_file(p))
    return out


def check_detector_tod(ds, path, det, planet: str, number: int) -> None:
    """Refuse (TODError, one line) a TOD that is not detector ``det``'s ``planet`` ``number``.

    Parameters
    ----------
    ds : xarray.Dataset
        The TOD read by :func:`~beaminfer.formats.tod.read_tod`.
    path : path-like
        Its file, for the message.
    det : Detector
        The detector it should belong to.
    planet : str
        The planet expected.
    number : int
        The transit number expected.
    """
    a = ds.attrs
    w = f"{path} (detector {det.name})"
    if str(a["planet"]) != planet:
        raise TODError(f"{w}: a {a['planet']} transit, {planet} expected")
    if "transit_number" in a and int(a["transit_number"]) != number:
        raise TODError(f"{w}: transit number {int(a['transit_number'])}, {number} expected")
    if "radiometer" in a and str(a["radiometer"]) != det.name:
        raise TODError(f"{w}: recorded for radiometer {a['radiometer']}")
    if "sample_rate_hz" in a:
        rate = float(a["sample_rate_hz"])
        if not math.isclose(rate, det.sample_rate_hz, rel_tol=RATE_RTOL):
            raise TODError(
                f"{w}: sample rate {rate:g} Hz, the detector's is {det.sample_rate_hz:g} Hz"
            )
    x, y = det.centre
    if "true_x_star" in a and "true_y_star" in a:
        tx, ty = float(a["true_x_star"]), float(a["true_y_star"])
        if math.hypot(tx - x, ty - y) > CENTRE_ATOL:
            raise TODError(
                f"{w}: simulated with the beam centred at ({tx:.6f}, {ty:.6f}), the "
                f"detector's centre is ({x:.6f}, {y:.6f})"
            )


def rebase_nominal(ds):
    """``ds`` with its nominal centre moved to :data:`NOMINAL_CENTRE` (module docstring).

    The file's values are kept as ``x_star_nominal_tod``, ``y_star_nominal_tod``. The
    data variables are unchanged (the planet's direction cosines are in the telescope
    frame, whatever the nominal centre).
    """
    ds = ds.copy()
    ds.attrs["x_star_nominal_tod"] = float(ds.attrs["x_star_nominal"])
    ds.attrs["y_star_nominal_tod"] = float(ds.attrs["y_star_nominal"])
    ds.attrs["x_star_nominal"], ds.attrs["y_star_nominal"] = NOMINAL_CENTRE
    return ds


def read_detector_tods(tod_dir, det, sc) -> list:
    """Read, check and rebase detector ``det``'s TODs (see the module docstring).

    Parameters
    ----------
    tod_dir : path-like
        The campaign's TOD folder.
    det : Detector
        The detector.
    sc : Scenario
        Its scenario (the planets and transit numbers of ``[targets]``).

    Returns
    -------
    list of xarray.Dataset
        One per transit, in targets order, nominal centre at the boresight.

    Raises
    ------
    TODError
        A file missing, unreadable, damaged or not the detector's; one line naming it.
    """
    wanted = [(p, k) for p in sc.targets.planets for k in sc.targets.transits]
    out = []
    for (planet, k), path in zip(wanted, tod_paths(tod_dir, det.name, sc), strict=True):
        if not path.is_file():
            raise TODError(f"detector {det.name}: TOD file not found: {path}")
        try:
            ds = read_tod(path)
        except TODError as exc:
            raise TODError(f"detector {det.name}: {exc}") from exc
        check_detector_tod(ds, path, det, planet, k)
        out.append(rebase_nominal(ds))
    return out
