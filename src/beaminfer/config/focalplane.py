"""Focal-plane files: the detectors of an instrument, read into frozen, validated dataclasses.

A focal-plane file (TOML) holds a name, a free-text ``source`` (where the numbers come
from), an optional ``[defaults]`` table whose keys every detector inherits, and one
``[[detector]]`` table per detector: its name, channel and frequency, the beam centre in
the telescope frame (direction cosines ``x_star``/``y_star``, or the polar angles
``theta_deg``/``phi_deg`` of Planck's LOS frame: x* = sin theta cos phi, y* = sin theta
sin phi), the beam to simulate (``fwhm_arcmin`` or ``sigma_arcmin``, ``ellipticity`` =
sigma_+/sigma_-, ``psi_ell_deg``), the polarisation angle, the noise (``net_uk_sqrt_s``
or ``white_sigma_mk``, ``f_knee_hz``, ``slope``) and the sample rate. Unknown keys,
wrong types and values that make no physical sense raise
:class:`~beaminfer.errors.ScenarioError` naming the file, the detector and the key. The
keys are documented in ``docs/campaign.md``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from beaminfer.config.schema import build, parse_toml, read_toml, reject_unknown, require
from beaminfer.constants import FWHM_PER_SIGMA
from beaminfer.errors import BeamInferError, ScenarioError
from beaminfer.formats.names import safe_name

NAN = float("nan")


@dataclass(frozen=True)
class Detector:
    """One detector (radiometer) of a focal plane; NaN marks a value not given."""

    name: str = ""
    channel: str = ""
    frequency_ghz: float = NAN
    x_star: float = NAN
    y_star: float = NAN
    theta_deg: float = NAN
    phi_deg: float = NAN
    fwhm_arcmin: float = NAN  # sqrt(FWHM_+ FWHM_-)
    sigma_arcmin: float = NAN  # sqrt(sigma_+ sigma_-); give this or fwhm_arcmin
    ellipticity: float = 1.0  # sigma_+ / sigma_- (the scenario's beam.r)
    psi_ell_deg: float = 0.0  # major axis from x_T towards y_T (the scenario's beam.eps_deg)
    pol_angle_deg: float = 0.0
    net_uk_sqrt_s: float = 0.0  # NET per radiometer; 0: use white_sigma_mk
    white_sigma_mk: float = 0.0  # per output sample
    f_knee_hz: float = 0.0
    slope: float = 1.0
    sample_rate_hz: float = NAN
    #: Detector-to-boresight quaternion (x, y, z, w), as litebird_sim's IMO ``quat``; empty:
    #: not given. Its line of sight must be the centre (x*, y*); the precessing scanning
    #: law takes it as the detector frame (``beam.detector_quat``).
    quat: tuple = ()

    @property
    def beam_sigma_arcmin(self) -> float:
        """sigma = sqrt(sigma_+ sigma_-) of the beam (arcmin)."""
        if math.isfinite(self.sigma_arcmin):
            return self.sigma_arcmin
        return self.fwhm_arcmin / FWHM_PER_SIGMA

    @property
    def centre(self) -> tuple[float, float]:
        """(x*, y*): the beam centre's direction cosines in the telescope frame."""
        if math.isfinite(self.x_star):
            return self.x_star, self.y_star
        th, ph = math.radians(self.theta_deg), math.radians(self.phi_deg)
        return math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph)


@dataclass(frozen=True)
class FocalPlane:
    """A loaded, validated focal plane: its detectors in file order and its text."""

    name: str
    source: str
    detectors: tuple[Detector, ...]
    text: str
    path: str

    @property
    def channels(self) -> dict[str, list[Detector]]:
        """Detectors by channel, channels in file order."""
        out: dict[str, list[Detector]] = {}
        for d in self.detectors:
            out.setdefault(d.channel, []).append(d)
        return out

    def select(self, names) -> FocalPlane:
        """The plane restricted to detectors (or channels) ``names``, in file order."""
        if not names:
            return self
        wanted = set(names)
        known = {d.name for d in self.detectors} | {d.channel for d in self.detectors}
        bad = sorted(wanted - known)
        require(not bad, f"{self.path}: no detector or channel named {', '.join(bad)}")
        dets = tuple(d for d in self.detectors if d.name in wanted or d.channel in wanted)
        return dataclasses.replace(self, detectors=dets)


def detector_digest(det: Detector) -> str:
    """SHA-256 (16 hex digits) of a detector's values: part of its task's input hash."""
    rec = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in vars(det).items()}
    if not det.quat:  # the digest of a plane without quaternions as before they existed
        del rec["quat"]
    return hashlib.sha256(json.dumps(rec, sort_keys=True).encode()).hexdigest()[:16]


_TOP = {"name", "source", "defaults", "detector"}


def _check(det: Detector, where: str) -> None:
    w = f"{where}: detector {det.name or '?'}"
    require(bool(det.name), f"{where}: a detector without a name")
    require(bool(det.channel), f"{w}: channel missing")
    try:  # a detector's name names its files: a name, never a path
        safe_name(det.name, "detector name")
        safe_name(det.channel, "channel name")
    except BeamInferError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    require(math.isfinite(det.frequency_ghz) and det.frequency_ghz > 0, f"{w}: frequency_ghz > 0")
    by_xy = math.isfinite(det.x_star) or math.isfinite(det.y_star)
    by_angle = math.isfinite(det.theta_deg) or math.isfinite(det.phi_deg)
    require(by_xy != by_angle, f"{w}: give the centre as x_star, y_star or as theta_deg, phi_deg")
    if by_xy:
        require(math.isfinite(det.x_star) and math.isfinite(det.y_star), f"{w}: x_star and y_star")
    else:
        require(
            math.isfinite(det.theta_deg) and math.isfinite(det.phi_deg),
            f"{w}: theta_deg and phi_deg",
        )
        require(0 <= det.theta_deg < 30, f"{w}: theta_deg must lie in [0, 30)")
    x, y = det.centre
    require(x * x + y * y < 0.25, f"{w}: beam centre too far off axis")
    has_f, has_s = math.isfinite(det.fwhm_arcmin), math.isfinite(det.sigma_arcmin)
    require(has_f != has_s, f"{w}: give one of fwhm_arcmin, sigma_arcmin")
    require(det.beam_sigma_arcmin > 0, f"{w}: the beam width must be > 0")
    require(det.ellipticity >= 1.0, f"{w}: ellipticity (sigma_+/sigma_-) must be >= 1")
    require(det.net_uk_sqrt_s >= 0 and det.white_sigma_mk >= 0, f"{w}: noise levels >= 0")
    require(
        det.net_uk_sqrt_s > 0 or det.white_sigma_mk > 0,
        f"{w}: give net_uk_sqrt_s or white_sigma_mk",
    )
    require(det.f_knee_hz >= 0, f"{w}: f_knee_hz must be >= 0")
    require(0 < det.slope < 2, f"{w}: slope must lie in (0, 2)")
    require(
        math.isfinite(det.sample_rate_hz) and det.sample_rate_hz > 0, f"{w}: sample_rate_hz > 0"
    )
    if det.quat:
        _check_quat(det, w)


def _check_quat(det: Detector, w: str) -> None:
    """A unit quaternion whose line of sight R(q) e_z is the detector's centre (x*, y*)."""
    q = det.quat
    require(
        len(q) == 4 and all(isinstance(v, (int, float)) for v in q),
        f"{w}: quat must be 4 numbers (x, y, z, w)",
    )
    qx, qy, qz, qw = (float(v) for v in q)
    require(
        abs(math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) - 1.0) < 1e-6, f"{w}: quat |q| = 1"
    )
    # third column of R(q): the line of sight in the boresight frame
    zx, zy = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx)
    x, y = det.centre
    require(
        abs(zx - x) < 1e-9 and abs(zy - y) < 1e-9,
        f"{w}: quat's line of sight ({zx:.9g}, {zy:.9g}) is not the centre ({x:.9g}, {y:.9g})",
    )


def loads(text: str, path: str = "<string>") -> FocalPlane:
    """Parse and validate focal-plane TOML text."""
    raw = parse_toml(text, str(path))
    reject_unknown(raw, _TOP, str(path))
    defaults = raw.get("defaults", {})
    build(Detector, defaults, "defaults", str(path))  # its keys and types checked
    tables = raw.get("detector", [])
    require(
        isinstance(tables, list) and len(tables) > 0,
        f"{path}: no [[detector]] table (a focal plane needs at least one detector)",
    )
    dets = []
    for i, table in enumerate(tables):
        require(isinstance(table, dict), f"{path}: detector {i + 1} must be a table")
        section = f"detector[{table.get('name', i + 1)}]"
        det = build(Detector, {**defaults, **table}, section, str(path))
        _check(det, str(path))
        dets.append(det)
    names = [d.name for d in dets]
    dup = sorted({n for n in names if names.count(n) > 1})
    require(not dup, f"{path}: detector name(s) repeated: {', '.join(dup)}")
    return FocalPlane(
        name=str(raw.get("name", Path(path).stem)),
        source=str(raw.get("source", "")),
        detectors=tuple(dets),
        text=text,
        path=str(path),
    )


def load(path) -> FocalPlane:
    """Load and validate a focal-plane file (a path, or the name of a shipped one)."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and (shipped := shipped_path(str(path))) is not None:
        p = shipped
    _, text = read_toml(p)
    return loads(text, str(p))


def shipped_path(name: str) -> Path | None:
    """The package's focal-plane file ``name`` (``"lfi"``), or None."""
    p = Path(str(files("beaminfer") / "data" / "focalplanes" / f"{name}.toml"))
    return p if p.is_file() else None


def dumps(fp_name: str, source: str, detectors) -> str:
    """Focal-plane TOML text of ``detectors`` (every field given, NaN ones left out)."""
    lines = [f"name = {json.dumps(fp_name)}", f"source = {json.dumps(source)}", ""]
    for d in detectors:
        lines.append("[[detector]]")
        for k, v in vars(d).items():
            if isinstance(v, float) and math.isnan(v):
                continue
            if isinstance(v, tuple) and not v:
                continue
            text = json.dumps(list(v) if isinstance(v, tuple) else v)
            if isinstance(v, float):  # numpy scalars too: a plain TOML float
                text = repr(float(v))
            elif isinstance(v, int) and not isinstance(v, bool):
                text = repr(int(v))
            lines.append(f"{k} = {text}")
        lines.append("")
    return "\n".join(lines)
