"""Scenario files: load a TOML scenario into frozen, validated dataclasses.

A scenario fixes everything a simulation needs (mission, scanning, beam,
targets, noise, systematics, seed) and the priors of the inference. Unknown
keys, wrong types and values that make no physical sense raise
:class:`~beaminfer.errors.ScenarioError` naming the key. The keys, units and
defaults are documented in ``docs/scenarios.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from beaminfer.config.paths import anchor_paths
from beaminfer.config.schema import build, parse_toml, read_toml, require
from beaminfer.constants import (
    DESIGN_X_STAR,
    DESIGN_Y_STAR,
    L2_DISTANCE_KM,
    PLANETS,
    SATURN_RING_TB_K,
)
from beaminfer.errors import ScenarioError
from beaminfer.formats.provenance import scenario_text

#: Tables owned by other commands; the core loader keeps them as raw dicts.
EXTENSION_TABLES = ("straylight", "cmb", "budget")


@dataclass(frozen=True)
class ScanLaw:
    """Parameters of the spin-axis law (see the scenario's ``[scanning]`` table)."""

    alpha_deg: float = 90.0
    spin_rate_rpm: float = 1.0
    pointing_period_h: float = 2.0
    #: "antisolar": s is the anti-solar direction at the start of each ring;
    #: "fixed_step": s steps by ``repointing_step_arcmin`` in longitude per ring,
    #: from the anti-solar direction at the mission start; "precessing": s precesses
    #: continuously about the anti-solar axis (kappa = ``precession_amplitude_deg``,
    #: T_p = ``precession_period_days``) and every sample has its own pointing
    #: (:mod:`beaminfer.geometry.precession`; LiteBIRD).
    spin_axis_law: str = "antisolar"
    repointing_step_arcmin: float = 5.0
    precession_amplitude_deg: float = 0.0
    precession_period_days: float = 182.625
    precession_phase_deg: float = 0.0
    #: Spin phase phi_s0 at the mission start ("precessing" law).
    spin_phase_deg: float = 0.0

    @property
    def spin_period_s(self) -> float:
        """One spin period in seconds."""
        return 60.0 / self.spin_rate_rpm

    @property
    def circles_per_ring(self) -> int:
        """Spin circles in one pointing period (rounded)."""
        return int(round(self.pointing_period_h * 3600.0 / self.spin_period_s))


@dataclass(frozen=True)
class Mission:
    """The ``[mission]`` table: start (TDB), duration, L2 orbit, ephemeris."""

    start: str = "2004-05-01T00:00:00"  # TDB; see docs/scenarios.md
    duration_days: float = 365.25
    ephemeris: str = "builtin"
    light_time: bool = True
    aberration: bool = False
    l2_distance_km: float = L2_DISTANCE_KM
    lissajous_amplitude_y_km: float = 0.0
    lissajous_amplitude_z_km: float = 0.0
    lissajous_period_days: float = 180.0
    #: a spacecraft state table (Horizons VECTORS, CSV, netCDF) replacing the L2 model
    spacecraft_ephemeris: str = ""
    #: a Horizons OBSERVER table of one planet seen from the spacecraft
    planet_table: str = ""


@dataclass(frozen=True)
class Scanning(ScanLaw):
    """The spin-axis law (:class:`~beaminfer.geometry.scanning.ScanLaw`) and the sampling."""

    sampling: str = "ring"  # "ring" (phase-binned rings) or "circle" (every spin circle)
    sample_step_arcmin: float = 5.0  # along the boresight circle
    patch_half_width_deg: float = 4.15

    def law(self) -> ScanLaw:
        """The spin-axis law alone (the sampling fields dropped)."""
        names = {f.name for f in dataclasses.fields(ScanLaw)}
        return ScanLaw(**{k: v for k, v in dataclasses.asdict(self).items() if k in names})

    @property
    def sample_rate_hz(self) -> float:
        """Samples per second implied by the along-scan step at this spin rate."""
        step_rad = math.radians(self.sample_step_arcmin / 60.0) / math.sin(
            math.radians(self.alpha_deg)
        )
        return (2.0 * math.pi / step_rad) * self.spin_rate_rpm / 60.0


@dataclass(frozen=True)
class Beam:
    """The ``[beam]`` table: the true beam (Eq. 1 parameters, or a grid file)."""

    kind: str = "gaussian"  # "gaussian" or "grid"
    sigma_arcmin: float = 14.01381
    r: float = 1.0
    eps_deg: float = 0.0
    x_star: float = DESIGN_X_STAR
    y_star: float = DESIGN_Y_STAR
    sidelobe_fraction: float = 0.0
    grid_file: str = ""  # GRASP .grd or physical-optics TOML, for kind = "grid"
    #: The detector-to-boresight quaternion (x, y, z, w) of the "precessing" law: the
    #: TOD's x_t, y_t are then the planet's direction cosines in this detector frame and
    #: x_star, y_star the beam centre in it (its pointing offset).
    detector_quat: tuple = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Targets:
    """The ``[targets]`` table: planets, transit numbers, disc model, T_b per planet."""

    planets: tuple[str, ...] = ("jupiter",)
    transits: tuple[int, ...] = (1,)
    # "projected": pi R_eq R_pol'(B), the disc seen from the spacecraft; "oblate": pi R_eq
    # R_pol; "paper": pi R_eq^2 (the paper's Eq. 2)
    disc: str = "projected"
    rings: bool = False  # Saturn's rings: the disc area they hide and their own emission
    ring_frequency_ghz: float = 30.0  # the band of the rings' T_b (constants.SATURN_RING_TB_K)
    t_b_k: dict = field(default_factory=dict)  # per planet; default the paper's values

    def brightness_k(self, name: str) -> float:
        """The brightness temperature (K) simulated for planet ``name``."""
        return float(self.t_b_k.get(name, PLANETS[name].t_b_paper_k))


@dataclass(frozen=True)
class Noise:
    """The ``[noise]`` table: white level (or NET), radiometers, 1/f knee and slope."""

    white_sigma_mk: float = 0.17  # per output sample; ignored when net_uk_sqrt_s is set
    net_uk_sqrt_s: float = 0.0
    radiometers: int = 1
    f_knee_hz: float = 0.0  # 0: no 1/f noise
    slope: float = 1.0


@dataclass(frozen=True)
class Systematics:
    """The ``[systematics]`` table: pointing errors and rotation smearing."""

    pointing_error: str = "none"  # "none", "uniform" (magnitude U(0, a)), "gaussian" (sd a/axis)
    pointing_error_arcmin: float = 1.0
    smearing: bool = False
    smearing_oversample: int = 9


@dataclass(frozen=True)
class Priors:
    """Inference priors (see docs/inference.md). NaN centres take the design values."""

    sigma_median_arcmin: float = 14.0
    sigma_log_sd: float = 0.2
    centroid_sd_arcmin: float = 5.0
    centroid_x_star: float = float("nan")
    centroid_y_star: float = float("nan")
    ln_r_sd: float = 0.3
    r_k_log_sd: float = 1.0
    pointing_scale_arcmin: float = 1.0


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario: its tables, the raw extension tables and its text.

    ``text`` is the file's text with its relative paths made absolute (:func:`loads`).
    """

    name: str
    description: str
    seed: int
    mission: Mission
    scanning: Scanning
    beam: Beam
    targets: Targets
    noise: Noise
    systematics: Systematics
    priors: Priors
    extensions: dict[str, Any]
    text: str
    path: str


_SECTIONS = {
    "mission": Mission,
    "scanning": Scanning,
    "beam": Beam,
    "targets": Targets,
    "noise": Noise,
    "systematics": Systematics,
    "priors": Priors,
}
_TOP = {"name", "description", "seed", *(_SECTIONS), *EXTENSION_TABLES}


#: The patch half-width must reach this many major-axis sigmas of a Gaussian beam: the
#: -25 dB contour, 10 ** (-2.5) = exp(-x ** 2 / 2), is at x = 3.39.
PATCH_BEAM_SIGMAS = 3.4
#: Upper bounds of the values whose size sets the work (a larger one would run for hours or
#: exhaust memory rather than fail): a century of mission, 0.01' sample steps, 1000
#: radiometers, 99 sub-samples per sample for the rotation smearing.
MAX_DURATION_DAYS = 36525.0
MIN_SAMPLE_STEP_ARCMIN = 0.01
MAX_RADIOMETERS = 1000
MAX_SMEARING_OVERSAMPLE = 99
#: The largest seed numpy's and JAX's generators take on every platform.
SEED_MAX = 2**32 - 1


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check(cond: bool, msg: str) -> None:
    require(cond, msg)


#: The spin-axis laws of ``scanning.spin_axis_law``.
SPIN_AXIS_LAWS = ("antisolar", "fixed_step", "precessing")


def _check_precessing(sc: Scenario) -> None:
    """What the continuous (precessing) law needs and does not yet model."""
    s, b = sc.scanning, sc.beam
    _check(
        s.sampling == "circle",
        "scanning.sampling must be 'circle' (every sample) with spin_axis_law = 'precessing'",
    )
    _check(
        sc.noise.f_knee_hz == 0,
        "noise.f_knee_hz must be 0 with spin_axis_law = 'precessing' (1/f noise across "
        "passes hours apart is not modelled yet: use white noise, campaign --noise white)",
    )
    _check(b.kind == "gaussian", "beam.kind must be 'gaussian' with spin_axis_law = 'precessing'")
    q = b.detector_quat
    _check(
        len(q) == 4 and all(_is_number(v) for v in q),
        f"beam.detector_quat must be 4 numbers (x, y, z, w), got {list(q)!r}",
    )
    norm = math.hypot(*(float(v) for v in q))  # no overflow for huge components
    _check(abs(norm - 1.0) < 1e-6, f"beam.detector_quat must be a unit quaternion (|q| = {norm})")


def validate(sc: Scenario) -> None:
    """Physical sanity of every value; raises ScenarioError naming the key."""
    m, s, b, t, n, y, p = (
        sc.mission,
        sc.scanning,
        sc.beam,
        sc.targets,
        sc.noise,
        sc.systematics,
        sc.priors,
    )
    from astropy.time import Time

    try:
        Time(m.start, scale="tdb")
    except ValueError as exc:
        raise ScenarioError(f"mission.start: not a date: {m.start!r}") from exc
    _check(
        0 < m.duration_days <= MAX_DURATION_DAYS,
        f"mission.duration_days must lie in (0, {MAX_DURATION_DAYS}], got {m.duration_days}",
    )
    _check(m.l2_distance_km >= 0, "mission.l2_distance_km must be >= 0")
    _check(m.lissajous_period_days > 0, "mission.lissajous_period_days must be > 0")
    _check(0.0 < s.alpha_deg < 180.0, f"scanning.alpha_deg must lie in (0, 180), got {s.alpha_deg}")
    _check(s.spin_rate_rpm > 0, "scanning.spin_rate_rpm must be > 0")
    _check(s.pointing_period_h > 0, "scanning.pointing_period_h must be > 0")
    _check(
        s.circles_per_ring >= 1,
        f"scanning: one spin period ({s.spin_period_s:.4g} s at spin_rate_rpm = "
        f"{s.spin_rate_rpm}) is longer than the pointing period ({s.pointing_period_h} h): "
        "a ring would hold no complete circle",
    )
    _check(
        s.spin_axis_law in SPIN_AXIS_LAWS,
        f"scanning.spin_axis_law must be one of {', '.join(SPIN_AXIS_LAWS)}",
    )
    if s.spin_axis_law == "precessing":
        _check_precessing(sc)
    _check(s.sampling in ("ring", "circle"), "scanning.sampling must be 'ring' or 'circle'")
    _check(
        s.sample_step_arcmin >= MIN_SAMPLE_STEP_ARCMIN,
        f"scanning.sample_step_arcmin must be >= {MIN_SAMPLE_STEP_ARCMIN}, got "
        f"{s.sample_step_arcmin}",
    )
    _check(0 < s.patch_half_width_deg < 30, "scanning.patch_half_width_deg must lie in (0, 30)")
    _check(0 <= s.precession_amplitude_deg < 90, "scanning.precession_amplitude_deg in [0, 90)")
    _check(s.precession_period_days > 0, "scanning.precession_period_days must be > 0")
    _check(b.kind in ("gaussian", "grid"), "beam.kind must be 'gaussian' or 'grid'")
    _check(b.sigma_arcmin > 0, f"beam.sigma_arcmin must be > 0, got {b.sigma_arcmin}")
    _check(b.r >= 1.0, f"beam.r must be >= 1 (r = sigma_+/sigma_-), got {b.r}")
    _check(
        math.hypot(b.x_star, b.y_star) < 0.5,
        "beam.x_star, beam.y_star: beam centre too far off axis",
    )
    _check(0 <= b.sidelobe_fraction < 1, "beam.sidelobe_fraction must lie in [0, 1)")
    if b.kind == "gaussian":
        # the patch must hold the main beam down to about -25 dB (3.4 sigma_+) around its
        # centre, else the fit sees only the core and returns a wrong, confident width
        sigma_major_arcmin = b.sigma_arcmin * math.sqrt(b.r)
        _check(
            s.patch_half_width_deg * 60.0 >= PATCH_BEAM_SIGMAS * sigma_major_arcmin,
            f"beam.sigma_arcmin = {b.sigma_arcmin} (major-axis sigma "
            f"{sigma_major_arcmin:.4g}') is too wide for scanning.patch_half_width_deg = "
            f"{s.patch_half_width_deg}: the patch must reach {PATCH_BEAM_SIGMAS} sigma "
            f"(the -25 dB contour), i.e. patch_half_width_deg >= "
            f"{PATCH_BEAM_SIGMAS * sigma_major_arcmin / 60.0:.3g}",
        )
    _check(b.kind != "grid" or bool(b.grid_file), "beam.grid_file is required for kind = 'grid'")
    _check(len(t.planets) > 0, "targets.planets must not be empty")
    for name in t.planets:
        _check(
            isinstance(name, str) and name in PLANETS,
            f"targets.planets: unknown planet {name!r} (known: {sorted(PLANETS)})",
        )
    for name, tb in t.t_b_k.items():
        _check(name in PLANETS, f"targets.t_b_k: unknown planet {name!r}")
        _check(
            _is_number(tb) and math.isfinite(tb) and tb > 0,
            f"targets.t_b_k.{name} must be a temperature in K > 0, got {tb!r}",
        )
    _check(len(t.transits) > 0, "targets.transits must not be empty (e.g. [1])")
    _check(
        all(_is_integer(k) and k >= 1 for k in t.transits),
        f"targets.transits: transit numbers are integers >= 1, got {list(t.transits)!r}",
    )
    _check(
        len(set(t.transits)) == len(t.transits) and len(set(t.planets)) == len(t.planets),
        "targets.planets and targets.transits must not repeat an entry",
    )
    _check(
        t.disc in ("projected", "oblate", "paper"),
        "targets.disc must be 'projected', 'oblate' or 'paper'",
    )
    _check(isinstance(t.rings, bool), "targets.rings must be true or false")
    _check(
        t.ring_frequency_ghz in SATURN_RING_TB_K,
        f"targets.ring_frequency_ghz must be one of {sorted(SATURN_RING_TB_K)} (GHz, the bands "
        f"of the ring brightness model), got {t.ring_frequency_ghz!r}",
    )
    _check(n.white_sigma_mk >= 0, "noise.white_sigma_mk must be >= 0")
    _check(n.net_uk_sqrt_s >= 0, "noise.net_uk_sqrt_s must be >= 0")
    _check(
        1 <= n.radiometers <= MAX_RADIOMETERS,
        f"noise.radiometers must lie in 1 .. {MAX_RADIOMETERS}, got {n.radiometers}",
    )
    _check(n.f_knee_hz >= 0, "noise.f_knee_hz must be >= 0")
    _check(0 < n.slope < 2, "noise.slope must lie in (0, 2)")
    _check(
        y.pointing_error in ("none", "uniform", "gaussian"),
        "systematics.pointing_error must be 'none', 'uniform' or 'gaussian'",
    )
    _check(y.pointing_error_arcmin >= 0, "systematics.pointing_error_arcmin must be >= 0")
    _check(
        1 <= y.smearing_oversample <= MAX_SMEARING_OVERSAMPLE,
        f"systematics.smearing_oversample must lie in 1 .. {MAX_SMEARING_OVERSAMPLE}, got "
        f"{y.smearing_oversample} (each sample is integrated over this many sub-samples)",
    )
    _check(0 <= sc.seed <= SEED_MAX, f"seed must lie in 0 .. 2**32 - 1, got {sc.seed}")
    for k in (
        "sigma_median_arcmin",
        "sigma_log_sd",
        "centroid_sd_arcmin",
        "ln_r_sd",
        "r_k_log_sd",
        "pointing_scale_arcmin",
    ):
        _check(getattr(p, k) > 0, f"priors.{k} must be > 0")


def read_extension_table(path, name: str) -> tuple[dict, str]:
    """The raw ``[name]`` table of a scenario file ({} when absent) and the file's text.

    For the commands that own a table of their own (``EXTENSION_TABLES``); they build it
    with :func:`beaminfer.config.schema.build`.
    """
    doc, text = read_toml(path)
    table = doc.get(name, {})
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: {name!r} must be a table")
    return table, text


def loads(text: str, path: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML text.

    Parameters
    ----------
    text : str
        The scenario's TOML text.
    path : str
        Its file; or a name in angle brackets (``"<ensemble scenario>"``) for text that is
        not a file's. For a file, every relative path the text names (``beam.grid_file``,
        ... :data:`~beaminfer.config.paths.PATH_KEYS`) is made absolute against the file's
        folder, in the dataclasses and in :attr:`Scenario.text` alike, so that every copy of
        the text (run folder, TOD attributes, ensemble, worker) names the same files.

    Returns
    -------
    Scenario
        The validated scenario.
    """
    if not str(path).startswith("<"):
        text = anchor_paths(text, Path(path).parent, str(path))
    raw = parse_toml(text, str(path))
    for k in raw:
        if k not in _TOP:
            raise ScenarioError(f"unknown key {k!r} in {path} (known: {', '.join(sorted(_TOP))})")
    parts = {n: build(cls, raw.get(n, {}), n, str(path)) for n, cls in _SECTIONS.items()}
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ScenarioError(f"seed: expected an integer, got {seed!r}")
    sc = Scenario(
        name=str(raw.get("name", Path(path).stem)),
        description=str(raw.get("description", "")),
        seed=seed,
        extensions={k: raw[k] for k in EXTENSION_TABLES if k in raw},
        text=text,
        path=str(path),
        **parts,
    )
    validate(sc)
    return sc


def embedded_scenario(attrs: Mapping, where: str = "<TOD scenario>") -> Scenario | None:
    """The scenario embedded in a TOD's (or posterior's) attributes, parsed.

    Parameters
    ----------
    attrs : mapping
        The Dataset's attributes.
    where : str
        Names the text in error messages.

    Returns
    -------
    Scenario or None
        None when no scenario text is embedded.

    Raises
    ------
    ScenarioError
        The embedded text is not a valid scenario.
    """
    text = scenario_text(attrs)
    return loads(text, where) if text.strip() else None


def load(path) -> Scenario:
    """Load and validate a scenario file."""
    _, text = read_toml(path)
    return loads(text, str(path))


def with_overrides(sc: Scenario, **sections) -> Scenario:
    """A copy of ``sc`` with fields replaced, e.g. ``beam={'r': 1.0}``; re-validated."""
    new = {}
    for name, changes in sections.items():
        if name == "seed":
            new["seed"] = changes
            continue
        new[name] = dataclasses.replace(getattr(sc, name), **changes)
    out = dataclasses.replace(sc, **new)
    validate(out)
    return out
