"""A focal plane from an IMO JSON file (litebird_sim's instrument-model layout).

The IMO (instrument model) flat file of LiteBIRD's InstrumentDB, as litebird_sim ships it
(``default_imo/schema.json.gz``, the PTEP release with all 4508 detectors) or as the ASI
SSDC exports it, is one JSON object (gzip-compressed or not) with

- ``entities``: a tree (``uuid``, ``name``, ``children``): satellite / telescope /
  channel / detector;
- ``quantities``: ``uuid``, ``name`` (``"detector_info"``, ``"channel_info"``, ...) and
  the ``entity`` they belong to;
- ``data_files``: versions of quantities (``uuid``, ``name``, ``quantity``,
  ``upload_date``, ``metadata``); a detector's ``detector_info`` metadata holds
  ``name``, ``channel``, ``bandcenter_ghz``, ``fwhm_arcmin``, ``ellipticity``,
  ``psi_rad`` (the beam's orientation; absent from the PTEP release: 0),
  ``pol_angle_rad``, ``net_ukrts``, ``fknee_mhz``, ``alpha``, ``sampling_rate_hz`` and
  ``quat`` (the detector-to-boresight quaternion, scalar last);
- ``releases``: ``tag`` and the ``data_files`` of each release.

Only the data file is read here (litebird_sim is not needed). For each quantity the data
file of the chosen release is taken (default: the last release; a file without
``releases`` takes each quantity's latest upload).

Into beaminfer's focal plane (:mod:`beaminfer.config.focalplane`):

- the beam centre: the detector's line of sight z_D = R(quat) e_z in the boresight frame,
  x* = z_D . x_T, y* = z_D . y_T (:func:`quaternion_offsets`); ``quat`` is kept for the
  precessing law's detector frame (``beam.detector_quat``);
- ``fwhm_arcmin`` and ``ellipticity`` as given (read as sqrt(FWHM_+ FWHM_-) and
  sigma_+/sigma_-); ``psi_ell_deg`` = degrees(``psi_rad``);
- the noise: the IMO's NET is in uK_CMB s^1/2, beaminfer's in antenna (Rayleigh-Jeans)
  temperature: net_RJ = net_CMB x^2 e^x / (e^x - 1)^2, x = h nu / (k T_CMB) at the band
  centre (:func:`cmb_to_rj`); ``f_knee_hz`` = ``fknee_mhz`` / 1000, ``slope`` = ``alpha``.
"""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np

from beaminfer.config.focalplane import Detector, FocalPlane, dumps, loads
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import refuse_existing, write_text_atomic
from beaminfer.ingest.quaternions import axes

#: T_CMB (K), Fixsen 2009.
T_CMB_K = 2.7255

#: The detector_info keys the reader needs (psi_rad and pol_angle_rad are optional).
REQUIRED_KEYS = (
    "name",
    "channel",
    "bandcenter_ghz",
    "fwhm_arcmin",
    "ellipticity",
    "net_ukrts",
    "fknee_mhz",
    "alpha",
    "sampling_rate_hz",
    "quat",
)


def cmb_to_rj(frequency_ghz: float) -> float:
    """dT_RJ / dT_CMB at ``frequency_ghz``: x^2 e^x / (e^x - 1)^2, x = h nu / k T_CMB."""
    from astropy import constants as c

    x = float(c.h.value) * frequency_ghz * 1e9 / (float(c.k_B.value) * T_CMB_K)
    return x * x * math.exp(x) / math.expm1(x) ** 2


def quaternion_offsets(quat) -> np.ndarray:
    """(x*, y*): direction cosines of each detector's line of sight in the boresight frame.

    Parameters
    ----------
    quat : array_like, shape (..., 4)
        Detector-to-boresight quaternions, scalar last.

    Returns
    -------
    numpy.ndarray, shape (..., 2)
    """
    q = np.asarray(quat, dtype=float)
    z = axes(q / np.linalg.norm(q, axis=-1, keepdims=True))[2]
    return z[..., :2]


def read_imo(path) -> dict:
    """The IMO JSON object of ``path`` (``.json`` or ``.json.gz``)."""
    p = Path(path)
    if not p.is_file():
        raise BeamInferError(f"{p}: no such IMO file")
    opener = gzip.open if p.suffix == ".gz" else open
    try:
        with opener(p, "rt", encoding="utf-8") as f:
            raw = json.load(f)
    except (OSError, ValueError) as exc:
        raise BeamInferError(f"{p}: not an IMO JSON file ({exc})") from exc
    if not isinstance(raw, dict) or "data_files" not in raw:
        raise BeamInferError(f"{p}: not an IMO JSON file (no 'data_files')")
    return raw


def detector_records(imo: dict, *, release: str = "", where: str = "<IMO>") -> list[dict]:
    """The ``detector_info`` metadata of every detector of a release, in file order.

    Parameters
    ----------
    imo : dict
        The IMO JSON object (:func:`read_imo`).
    release : str
        Release tag; empty: the last release (or each quantity's latest upload when the
        file lists no releases).
    where : str
        The file, for messages.

    Returns
    -------
    list of dict
    """
    files = [f for f in imo["data_files"] if f.get("name") == "detector_info"]
    releases = imo.get("releases") or []
    if releases:
        tags = [r["tag"] for r in releases]
        if release and release not in tags:
            raise BeamInferError(f"{where}: no release {release!r} (has {', '.join(tags)})")
        rel = releases[tags.index(release)] if release else releases[-1]
        chosen = set(rel["data_files"])
        files = [f for f in files if f["uuid"] in chosen]
    else:
        if release:
            raise BeamInferError(f"{where}: lists no releases, {release!r} asked for")
        latest: dict = {}
        for f in files:
            key = f.get("quantity", f["uuid"])
            if key not in latest or f.get("upload_date", "") > latest[key].get("upload_date", ""):
                latest[key] = f
        files = [f for f in files if latest.get(f.get("quantity", f["uuid"])) is f]
    out = []
    for f in files:
        meta = f.get("metadata") or {}
        missing = [k for k in REQUIRED_KEYS if k not in meta]
        if missing:
            raise BeamInferError(
                f"{where}: detector_info {meta.get('name', f['uuid'])} lacks {', '.join(missing)}"
            )
        out.append(meta)
    if not out:
        raise BeamInferError(f"{where}: no detector_info data file")
    return out


def imo_detector(meta: dict) -> Detector:
    """One beaminfer :class:`~beaminfer.config.focalplane.Detector` from its IMO metadata."""
    q = np.asarray(meta["quat"], dtype=float)
    q = q / np.linalg.norm(q)
    x, y = (float(v) for v in quaternion_offsets(q))
    nu = float(meta["bandcenter_ghz"])
    return Detector(
        name=str(meta["name"]),
        channel=str(meta["channel"]),
        frequency_ghz=nu,
        x_star=x,
        y_star=y,
        fwhm_arcmin=float(meta["fwhm_arcmin"]),
        ellipticity=float(meta["ellipticity"]),
        psi_ell_deg=math.degrees(float(meta.get("psi_rad", 0.0))),
        pol_angle_deg=math.degrees(float(meta.get("pol_angle_rad", 0.0))),
        net_uk_sqrt_s=float(meta["net_ukrts"]) * cmb_to_rj(nu),
        f_knee_hz=float(meta["fknee_mhz"]) / 1000.0,
        slope=float(meta["alpha"]),
        sample_rate_hz=float(meta["sampling_rate_hz"]),
        quat=tuple(float(v) for v in q),
    )


def imo_focal_plane(
    path, *, channels=(), detectors=(), release: str = "", name: str = ""
) -> FocalPlane:
    """beaminfer's focal plane of the detectors of an IMO file (module notes).

    Parameters
    ----------
    path : str or Path
        The IMO JSON file.
    channels : sequence of str
        Keep these channels (``"M1-140"``); empty: all.
    detectors : sequence of str
        Keep these detectors (with ``channels``: those of either); empty: all.
    release : str
        Release tag (:func:`detector_records`).
    name : str
        The focal plane's name; empty: ``imo_<release>``.

    Returns
    -------
    FocalPlane
        Validated, its ``text`` the focal-plane TOML to write.
    """
    imo = read_imo(path)
    recs = detector_records(imo, release=release, where=str(path))
    known_ch = {r["channel"] for r in recs}
    known_det = {r["name"] for r in recs}
    bad = sorted(set(channels) - known_ch) + sorted(set(detectors) - known_det)
    if bad:
        raise BeamInferError(f"{path}: no channel or detector named {', '.join(bad)}")
    if channels or detectors:
        ch, de = set(channels), set(detectors)
        recs = [r for r in recs if r["channel"] in ch or r["name"] in de]
    dets = [imo_detector(r) for r in recs]
    tag = release or ((imo.get("releases") or [{}])[-1].get("tag", "latest"))
    src = (
        f"IMO {Path(path).name}, release {tag}: {len(dets)} detector(s); NET converted "
        "from uK_CMB to uK_RJ at the band centre; centres from the detector quaternions"
    )
    text = dumps(name or f"imo_{tag}", src, dets)
    return loads(text, str(path))


def write_imo_focal_plane(path, out, *, force: bool = False, **options) -> Path:
    """Write :func:`imo_focal_plane`'s TOML to ``out`` (atomically); returns its path."""
    out = Path(out)
    refuse_existing([out], force)
    fp = imo_focal_plane(path, **options)
    return write_text_atomic(out, fp.text)
