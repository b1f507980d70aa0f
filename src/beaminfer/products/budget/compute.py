"""The T_b error budget: every factor pushed forward draw by draw (see the package docstring)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.beams.sidelobe import SidelobeError, sidelobe_from_beam_model
from beaminfer.constants import PLANETS, RAD_PER_ARCMIN, SATURN_RING_TB_K, planet
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import sha256_file
from beaminfer.formats.provenance import version_record
from beaminfer.instrument.planet_disc import saturn_ring_areas_km2, spheroid_area_km2
from beaminfer.products.budget.draws import DISCS, BeamDraws, draws_from_posterior


class BudgetError(BeamInferError):
    """An option of the brightness-temperature budget has a bad value."""


#: Distance errors (km, 1-sigma) of the planet ephemerides. "builtin": astropy's
#: built-in ERFA ephemeris (eraPlan94, Simon et al. 1994), RMS position error against
#: JPL DE200 over 1960-2025 as quoted in the ERFA/SOFA documentation of eraPlan94.
#: "jpl": a conservative round figure for a JPL DE4xx kernel, whose range errors for
#: Jupiter and Saturn are at the level of tens of km or below (Folkner et al. 2014,
#: IPN Progress Report 42-196); pass ``distance_error_km`` for a better number.
EPHEMERIS_DISTANCE_ERR_KM = {
    "builtin": {"jupiter": 71700.0, "saturn": 199000.0},
    "jpl": {"jupiter": 100.0, "saturn": 100.0},
}

#: Top-level sources of the budget, in table order (the names ``exclude`` takes).
SOURCES = ("beam", "calibration", "sidelobe", "radii", "distance", "rings")
LABELS = {
    "beam": "beam statistics (posterior)",
    "r_k": "r_k alone",
    "omega_main": "Omega_main alone",
    "correlation": "r_k-Omega_main correlation",
    "calibration": "calibration",
    "sidelobe": "sidelobe fraction",
    "radii": "planet radii",
    "radius_eq": "R_eq",
    "radius_pol": "R_pol",
    "distance": "ephemeris distance",
    "rings": "Saturn's rings",
    "residual": "Monte Carlo residual",
    "total": "total",
}
PRESETS = ("paper", "planck")
#: f_sl assumed for posteriors whose data do not record one (not simulated, or mixed).
ASSUMED_SIDELOBE_FRACTION = 0.025
#: The budget's options and their defaults (the keyword arguments of :func:`tb_budget`);
#: ``sidelobe_fraction`` None: the fraction the data record (the simulated one).
DEFAULTS = {
    "calibration": 0.01,
    "calibration_factor": 1.0,
    "sidelobe_fraction": None,
    "sidelobe_rel_error": 0.3,
    "radius_error_scale": 1.0,
    "distance_error_km": None,
    "disc": None,
    "same_tb": False,
    "exclude": (),
    "presets": PRESETS,
    "calibration_scope": "channel",
    "rings": None,
    "ring_frequency_ghz": 30.0,
    "n_mc": 1 << 18,
    "seed": 0,
}
#: ``calibration_scope``: one calibration error for every transit ("channel"), or one per
#: radiometer (the transits' ``radiometers``), independent between radiometers.
CALIBRATION_SCOPES = ("channel", "radiometer")


# -- the budget ----------------------------------------------------------------------------------
def _check_options(o: dict) -> None:
    def number(key, lo=None, hi=None, lo_open=False, hi_open=False):
        v = o[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise BudgetError(f"{key} must be a finite number, got {v!r}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise BudgetError(f"{key} must be {'>' if lo_open else '>='} {lo}, got {v}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise BudgetError(f"{key} must be {'<' if hi_open else '<='} {hi}, got {v}")

    number("calibration", 0.0, 0.5)
    number("calibration_factor", 0.0, lo_open=True)
    number("sidelobe_fraction", 0.0, 1.0, hi_open=True)
    number("sidelobe_rel_error", 0.0, 10.0)
    number("radius_error_scale", 0.0)
    if o["distance_error_km"] is not None:
        number("distance_error_km", 0.0)
    if o["calibration_scope"] not in CALIBRATION_SCOPES:
        raise BudgetError(
            f"calibration_scope must be one of {CALIBRATION_SCOPES}, got {o['calibration_scope']!r}"
        )
    if o["ring_frequency_ghz"] not in SATURN_RING_TB_K:
        raise BudgetError(
            f"ring_frequency_ghz must be one of {sorted(SATURN_RING_TB_K)}, "
            f"got {o['ring_frequency_ghz']!r}"
        )
    if o["disc"] not in (None, *DISCS):
        raise BudgetError(f"disc must be one of {DISCS}, got {o['disc']!r}")
    bad = [s for s in o["exclude"] if s not in SOURCES]
    if bad:
        raise BudgetError(f"exclude: unknown source(s) {bad} (known: {', '.join(SOURCES)})")
    bad = [s for s in o["presets"] if s not in PRESETS]
    if bad:
        raise BudgetError(f"presets: unknown preset(s) {bad} (known: {', '.join(PRESETS)})")
    if isinstance(o["n_mc"], bool) or not isinstance(o["n_mc"], int) or o["n_mc"] < 1024:
        raise BudgetError(f"n_mc must be an integer >= 1024, got {o['n_mc']!r}")
    if isinstance(o["seed"], bool) or not isinstance(o["seed"], int) or o["seed"] < 0:
        raise BudgetError(f"seed must be an integer >= 0, got {o['seed']!r}")


def check_budget_table(table: dict, where: str = "[budget]") -> None:
    """Check a scenario's ``[budget]`` table before any work: keys and values.

    Parameters
    ----------
    table : dict
        The raw table (keyword arguments of :func:`tb_budget`).
    where : str
        Its name, for the message.

    Raises
    ------
    BudgetError
        An unknown key or a value :func:`tb_budget` would refuse, named.
    """
    if not isinstance(table, dict):
        raise BudgetError(f"{where}: expected a table, got {table!r}")
    unknown = sorted(set(table) - set(DEFAULTS))
    if unknown:
        raise BudgetError(
            f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(DEFAULTS))})"
        )
    opts = {**DEFAULTS, **table}
    if opts["sidelobe_fraction"] is None:  # taken from the data later; checked then
        opts["sidelobe_fraction"] = 0.0
    for key in ("exclude", "presets"):
        if isinstance(opts[key], str) or not hasattr(opts[key], "__iter__"):
            raise BudgetError(f"{where}: {key} must be a list, got {opts[key]!r}")
    try:
        _check_options(opts)
    except BudgetError as exc:
        raise BudgetError(f"{where}: {exc}") from None


def _signed_sqrt(v: float) -> float:
    return math.copysign(math.sqrt(abs(v)), v)


def _normal_from_uniform(u: np.ndarray, lo: float = -np.inf, hi: float = np.inf) -> np.ndarray:
    """Standard normal deviates truncated to [lo, hi], by the inverse CDF of ``u``."""
    from scipy.special import ndtr, ndtri

    a, b = ndtr(lo), ndtr(hi)
    return ndtri(np.clip(a + u * (b - a), 1e-300, 1.0 - 1e-16))


#: Sobol dimensions: the common sources take dimensions 0..N-1 of stream [seed, 1], the
#: rings dimension N of stream [seed, 3], the radiometer calibrations N+1.. of [seed, 2]:
#: the same dimension of two scrambled Sobol streams is strongly correlated (|r| ~ 0.75,
#: the leading digit is shared), distinct dimensions are not.
_COMMON_COLUMNS = ["calibration", "sidelobe"] + [
    f"{kind}_{pl}" for pl in PLANETS for kind in ("radius_eq", "radius_pol", "distance")
]
_RING_DIM = len(_COMMON_COLUMNS)


def _common_uniforms(n: int, seed: int) -> dict:
    """Scrambled-Sobol uniforms, one column per independent source of every planet.

    Randomised quasi-Monte Carlo keeps the sample cross covariances of the
    independent sources near zero, so their variances add up to the total.
    """
    from scipy.stats import qmc

    cols = _COMMON_COLUMNS
    u = qmc.Sobol(len(cols), scramble=True, seed=np.random.default_rng([seed, 1])).random_base2(
        int(math.log2(n))
    )
    return {c: u[:, i] for i, c in enumerate(cols)}


@dataclass
class _Transit:
    file: int
    column: int
    event: str
    planet: str
    distance_km: float
    disc: str | None
    truth_t_b_k: float
    sub_latitude_deg: float | None = None
    radiometer: str = ""


@dataclass
class _Setup:
    """Everything the per-target budgets share: options, beam and common-source draws."""

    opts: dict
    n: int
    draws: list
    ln_rk: list  # per file (n_draws, n_transits): ln(r_k / K)
    ln_om: list  # per file (n_draws,): ln(Omega_main / sr), on the sphere where known
    ln_om_plane: list  # per file (n_draws,): ln(2 pi sigma^2 [x plane_factor]), the plane integral
    index: list  # per file (n,): which posterior draw each Monte Carlo draw uses
    u: dict  # uniforms of the independent sources
    cal: dict  # radiometer ("" for the channel) -> ln(c / c0) draws
    sidelobe: np.ndarray  # -ln((1 - f_sl) / (1 - f0))
    ephemeris: str

    @property
    def off(self) -> set:
        return set(self.opts["exclude"])

    def dist_err_km(self, pl: str) -> float:
        if self.opts["distance_error_km"] is not None:
            return float(self.opts["distance_error_km"])
        return EPHEMERIS_DISTANCE_ERR_KM[self.ephemeris][pl]


def _setup(draws: list, opts: dict) -> _Setup:
    n = 1 << math.ceil(math.log2(opts["n_mc"]))
    seed = opts["seed"]
    ln_rk, ln_om, ln_om_plane, index = [], [], [], []
    for f, d in enumerate(draws):
        ln_rk.append(np.log(d.r_k_mk * 1e-3))
        ln_om_plane.append(np.log(2.0 * math.pi * (d.sigma_arcmin * RAD_PER_ARCMIN) ** 2))
        if d.plane_factor is not None:  # a Gauss-Hermite beam's own plane integral
            ln_om_plane[-1] = ln_om_plane[-1] + np.log(d.plane_factor)
        fac = d.sphere_factor
        ln_om.append(ln_om_plane[-1] + (0.0 if fac is None else np.log(fac)))
        rng = np.random.default_rng([seed, 100 + f])
        index.append(rng.permutation(np.resize(np.arange(d.n_draws), n)))
    u = _common_uniforms(n, seed)
    off = set(opts["exclude"])
    s_cal = opts["calibration"]
    cal = {"": np.zeros(n)}
    if "calibration" not in off and s_cal > 0:
        cal[""] = np.log1p(s_cal * _normal_from_uniform(u["calibration"], -1.0 / s_cal))
    if opts["calibration_scope"] == "radiometer":
        cal = _radiometer_calibrations(draws, n, seed, 0.0 if "calibration" in off else s_cal)
    f0 = opts["sidelobe_fraction"]
    s_f = opts["sidelobe_rel_error"] * f0
    sl = np.zeros(n)
    if "sidelobe" not in off and s_f > 0:
        z = _normal_from_uniform(u["sidelobe"], -f0 / s_f, (1.0 - f0) / s_f)
        f = np.minimum(f0 + s_f * z, 1.0 - 1e-12)
        sl = -np.log1p(-(f - f0) / (1.0 - f0))
    ephem = {d.meta.get("ephemeris") for d in draws}
    return _Setup(
        opts,
        n,
        draws,
        ln_rk,
        ln_om,
        ln_om_plane,
        index,
        u,
        cal,
        sl,
        "builtin" if ephem <= {"builtin", None} else "jpl",
    )


def _radiometers(d) -> tuple:
    """The radiometer of each transit of a BeamDraws ("" when unrecorded)."""
    return tuple(r or "" for r in (d.radiometers or ("",) * d.n_transits))


def _radiometer_calibrations(draws: list, n: int, seed: int, s_cal: float) -> dict:
    """ln(c / c0) per radiometer: independent between radiometers, one for all its transits.

    Uses its own scrambled-Sobol stream (seed [seed, 2]), one dimension per radiometer,
    none of them a dimension another source uses.
    """
    from scipy.stats import qmc

    names = sorted({r for d in draws for r in _radiometers(d)})
    if s_cal <= 0:
        return {r: np.zeros(n) for r in names}
    first = _RING_DIM + 1  # dimensions no other stream uses (see _COMMON_COLUMNS)
    u = qmc.Sobol(first + len(names), scramble=True, seed=np.random.default_rng([seed, 2]))
    u = u.random_base2(int(math.log2(n)))
    return {
        r: np.log1p(s_cal * _normal_from_uniform(u[:, first + i], -1.0 / s_cal))
        for i, r in enumerate(names)
    }


def _notes(draws: list, opts: dict) -> list[str]:
    notes = []
    plane = [d.label or "beam draws" for d in draws if d.sphere_factor is None]
    if plane:
        notes.append(
            f"{', '.join(plane)}: no beam centre in the draws: Omega_main is the plane "
            "integral 2 pi sigma^2, about 0.5 % below the sphere's at 5.6 deg off axis"
        )
    f0, disc = opts["sidelobe_fraction"], opts["disc"]
    for d in draws:
        fsl_sim = d.meta.get("sim_sidelobe_fraction")
        if fsl_sim is not None and abs(fsl_sim - f0) > 1e-12:
            notes.append(
                f"{d.label}: the simulation used f_sl = {fsl_sim:g}, the budget assumes "
                f"f_sl = {f0:g} (T_b scales by (1 - f_sim)/(1 - f_sl))"
            )
        if disc is not None and d.disc is not None and d.disc != disc:
            notes.append(
                f"{d.label}: the data were made with disc = {d.disc!r}, T_b uses disc = {disc!r}"
            )
    if disc is None and any(d.disc is None for d in draws):
        notes.append("disc convention unknown for some posterior(s): using the oblate disc")
    if opts["distance_error_km"] is None and any(d.meta.get("ephemeris") is None for d in draws):
        notes.append(
            "ephemeris of the distances unknown: assumed the built-in (ERFA) ephemeris's "
            "errors; pass distance_error_km (--distance-error-km) for your ephemeris"
        )
    return notes


def _beam_covariance(s: _Setup, trs: list, areas) -> tuple[np.ndarray, np.ndarray]:
    """Central ln(r_k Omega_main <d>^2 / A) per transit and their posterior covariance.

    Transits of different posteriors are independent (zero covariance).
    """
    x_c = np.array(
        [
            s.ln_rk[t.file][:, t.column].mean()
            + s.ln_om[t.file].mean()
            + 2 * math.log(t.distance_km)
            - math.log(a)
            for t, a in zip(trs, areas, strict=True)
        ]
    )
    cov = np.zeros((len(trs), len(trs)))
    for a, ta in enumerate(trs):
        for b, tb in enumerate(trs):
            if ta.file == tb.file:
                xa = s.ln_rk[ta.file][:, ta.column] + s.ln_om[ta.file]
                xb = s.ln_rk[tb.file][:, tb.column] + s.ln_om[tb.file]
                cov[a, b] = np.mean((xa - xa.mean()) * (xb - xb.mean()))
    return x_c, cov


def _target_budget(s: _Setup, trs: list, notes: list) -> dict:
    """The T_b draws and the budget table of one transit or one combination of transits."""
    o, off, n = s.opts, s.off, s.n
    pl = trs[0].planet
    p_data = planet(pl)
    known = {t.disc for t in trs if t.disc}
    if o["disc"] is None and len(known) > 1:
        raise BudgetError(
            f"{pl}: the transits were made with different disc conventions {sorted(known)}; "
            "choose one (disc, --disc)"
        )
    disc = o["disc"] or (known.pop() if known else "oblate")
    if disc == "projected" and any(t.sub_latitude_deg is None for t in trs):
        notes.append(
            f"{pl}: the sub-spacecraft latitude of some transit is unknown: the oblate disc "
            "pi R_eq R_pol is used (B = 0) instead of the projected one"
        )
        disc = "oblate"
    b_rad = [None if t.sub_latitude_deg is None else math.radians(t.sub_latitude_deg) for t in trs]
    r_eq, r_pol = p_data.radius_eq_km, p_data.radius_pol_km
    areas = [float(spheroid_area_km2(disc, r_eq, r_pol, b)) for b in b_rad]
    x_c, cov = _beam_covariance(s, trs, areas)
    w = np.ones(1)
    if len(trs) > 1:
        w = np.linalg.solve(cov, np.ones(len(trs)))
        w /= w.sum()

    # ln-T_b terms of each source (deviations from the central value)
    a_term, b_term = np.zeros(n), np.zeros(n)
    if "beam" not in off:
        for wt, t in zip(w, trs, strict=True):
            rk, om, idx = s.ln_rk[t.file][:, t.column], s.ln_om[t.file], s.index[t.file]
            a_term += wt * (rk[idx] - rk.mean())
            b_term += wt * (om[idx] - om.mean())
    scale = o["radius_error_scale"]
    e_eq = scale * p_data.radius_eq_err_km / p_data.radius_eq_km
    e_pol = scale * p_data.radius_pol_err_km / p_data.radius_pol_km
    eq, pol, dist = np.zeros(n), np.zeros(n), np.zeros(n)
    if "radii" not in off:
        # each radius varied alone: -ln(A'/A) per transit, weighted as the transits are
        r_eq_d = r_eq * (1.0 + e_eq * _normal_from_uniform(s.u[f"radius_eq_{pl}"]))
        r_pol_d = r_pol * (1.0 + e_pol * _normal_from_uniform(s.u[f"radius_pol_{pl}"]))
        for wt, b, a in zip(w, b_rad, areas, strict=True):
            eq -= wt * np.log(spheroid_area_km2(disc, r_eq_d, r_pol, b) / a)
            if disc != "paper":
                pol -= wt * np.log(spheroid_area_km2(disc, r_eq, r_pol_d, b) / a)
    if "distance" not in off:
        z_d = _normal_from_uniform(s.u[f"distance_{pl}"])  # common to the planet's transits
        for wt, t in zip(w, trs, strict=True):
            dist += wt * 2.0 * np.log1p(s.dist_err_km(pl) / t.distance_km * z_d)
    radii = eq + pol
    cal = np.zeros(n)
    for wt, t in zip(w, trs, strict=True):  # a radiometer's error is common to its transits
        cal += wt * s.cal.get(t.radiometer if o["calibration_scope"] == "radiometer" else "")

    ln_tc = math.log(o["calibration_factor"]) + float(w @ x_c) - math.log1p(-o["sidelobe_fraction"])
    # the paper's plane integral, for comparison: T_b scales with Omega_main
    ln_plane = float(
        sum(
            wt * (s.ln_om_plane[t.file].mean() - s.ln_om[t.file].mean())
            for wt, t in zip(w, trs, strict=True)
        )
    )
    sidelobe = s.sidelobe
    rings = _ring_setup(s, trs, pl, b_rad, areas, disc, notes, w)
    if rings is not None:  # T_disc = (T_eff - T_ring rho_R) / (1 - rho_H), term by term
        t_eff = math.exp(ln_tc)
        k = t_eff - rings["t_ring"] * rings["rho_ring"]

        def disc_term(term):
            return np.log((t_eff * np.exp(term) - rings["t_ring"] * rings["rho_ring"]) / k)

        a_term, b_term, cal, sidelobe = map(disc_term, (a_term, b_term, cal, sidelobe))
        eq, pol, dist = map(disc_term, (eq, pol, dist))
        radii = disc_term(radii)
        ring_term = np.log((k - (rings["draws"] - rings["t_ring"]) * rings["rho_ring"]) / k)
        ln_tc = math.log(k / (1.0 - rings["rho_hidden"]))
    beam = a_term + b_term
    ln_t = ln_tc + beam + cal + sidelobe + radii + dist
    if rings is not None:
        ln_t = ln_t + ring_term
    t_b, t_c = np.exp(ln_t), math.exp(ln_tc)
    var_total, var_k_total = float(np.var(ln_t)), float(np.var(t_b))

    def row(source, term=None, parent=None, inp="", var_ln=None, var_k=None):
        var_ln = float(np.var(term)) if var_ln is None else var_ln
        var_k = float(np.var(t_c * np.exp(term))) if var_k is None else var_k
        return {
            "source": source,
            "label": LABELS[source],
            "parent": parent,
            "excluded": (parent or source) in off,
            "input": inp,
            "variance_ln": var_ln,
            "share": var_ln / var_total if var_total > 0 else 0.0,
            "sigma_pct": 100.0 * _signed_sqrt(var_ln),
            "sigma_k": _signed_sqrt(var_k),
            "_var_k": var_k,
        }

    cov_ab = float(np.mean((a_term - a_term.mean()) * (b_term - b_term.mean())))
    rho = cov_ab / math.sqrt(max(float(np.var(a_term) * np.var(b_term)), 1e-300))
    f0 = o["sidelobe_fraction"]
    dist_src = "given" if o["distance_error_km"] is not None else f"{s.ephemeris} ephemeris"
    rows = [
        row(
            "beam",
            beam,
            inp=f"{sum(s.draws[f].n_draws for f in {t.file for t in trs})} posterior draws",
        ),
        row("r_k", a_term, "beam"),
        row("omega_main", b_term, "beam"),
    ]
    rows.append(
        row(
            "correlation",
            parent="beam",
            inp=f"rho = {rho:+.3f}",
            var_ln=2.0 * cov_ab,
            var_k=rows[0]["_var_k"] - rows[1]["_var_k"] - rows[2]["_var_k"],
        )
    )
    rows += [
        row(
            "calibration",
            cal,
            inp=f"{100 * o['calibration']:g} %"
            + (" per radiometer" if o["calibration_scope"] == "radiometer" else ""),
        ),
        row("sidelobe", sidelobe, inp=f"f_sl = {f0:g} +- {100 * o['sidelobe_rel_error']:g} %"),
        row("radii", radii, inp="IAU 2015" + (f" x {scale:g}" if scale != 1 else "")),
        row(
            "radius_eq",
            eq,
            "radii",
            f"{p_data.radius_eq_km:g} +- {e_eq * p_data.radius_eq_km:g} km",
        ),
    ]
    if disc != "paper":
        rows.append(
            row(
                "radius_pol",
                pol,
                "radii",
                f"{p_data.radius_pol_km:g} +- {e_pol * p_data.radius_pol_km:g} km",
            )
        )
    rows.append(row("distance", dist, inp=f"{s.dist_err_km(pl):g} km ({dist_src})"))
    if rings is not None:
        rows.append(row("rings", ring_term, inp=rings["input"]))
    top = [r for r in rows if r["parent"] is None]
    rows.append(
        row(
            "residual",
            inp="cross terms (K: and nonlinearity)",
            var_ln=var_total - sum(r["variance_ln"] for r in top),
            var_k=var_k_total - sum(r["_var_k"] for r in top),
        )
    )
    rows.append(row("total", var_ln=var_total, var_k=var_k_total))

    q = np.percentile(t_b, [2.5, 16.0, 50.0, 84.0, 97.5])
    sd_k = float(np.std(t_b))
    truths = {t.truth_t_b_k for t in trs}
    truth = truths.pop() if len(truths) == 1 else math.nan
    target = {
        "target": trs[0].event if len(trs) == 1 else f"{pl.capitalize()} (combined)",
        "planet": pl,
        "combined": len(trs) > 1,
        "events": [t.event for t in trs],
        "posteriors": list(dict.fromkeys(s.draws[t.file].label for t in trs)),
        "disc": disc,
        "disc_area_km2": areas[0] if len(areas) == 1 else areas,
        "sub_latitude_deg": [t.sub_latitude_deg for t in trs],
        "solid_angle": "sphere"
        if all(s.draws[t.file].sphere_factor is not None for t in trs)
        else "plane",
        "omega_main_sr": {
            "sphere": [math.exp(s.ln_om[t.file].mean()) for t in trs],
            "plane": [math.exp(s.ln_om_plane[t.file].mean()) for t in trs],
        },
        "t_b_k_plane_central": t_c * math.exp(ln_plane),
        "rings": None if rings is None else {k: v for k, v in rings.items() if k != "draws"},
        "mean_distance_km": [t.distance_km for t in trs],
        "weights": w.tolist(),
        "t_b_k": {
            "central": t_c,
            "mean": float(np.mean(t_b)),
            "median": float(q[2]),
            "sd": sd_k,
            "ci68": [float(q[1]), float(q[3])],
            "ci95": [float(q[0]), float(q[4])],
        },
        "relative_error": math.sqrt(var_total),
        "rows": rows,
        "comparisons": _comparisons(p_data, float(q[2]), sd_k, o["presets"]),
        "truth_t_b_k": truth if math.isfinite(truth) else None,
        "_t_b_draws": t_b,
    }
    if math.isfinite(truth):
        target["truth_in_ci68"] = bool(q[1] <= truth <= q[3])
        target["truth_in_ci95"] = bool(q[0] <= truth <= q[4])
    if len(trs) > 1:
        from scipy.stats import chi2

        x_k = x_c
        if rings is not None:  # each transit's disc T_b, with its own ring geometry (B)
            te = o["calibration_factor"] * np.exp(x_c) / (1.0 - o["sidelobe_fraction"])
            te = te - rings["t_ring"] * np.asarray(rings["rho_ring_each"])
            x_k = np.log(te / (1.0 - np.asarray(rings["rho_hidden_each"])))
        r = x_k - float(w @ x_k)
        c2 = float(r @ np.linalg.solve(cov, r))
        pv = float(chi2.sf(c2, len(trs) - 1))
        target["consistency"] = {"chi2": c2, "dof": len(trs) - 1, "p_value": pv}
        if pv < 0.01:
            notes.append(
                f"{target['target']}: the transits' T_b disagree beyond the beam statistics "
                f"(chi2 = {c2:.1f} for {len(trs) - 1} DOF, p = {pv:.2g}): T_b may vary "
                "between transits, or the posteriors are too narrow"
            )
    return target


def _ring_setup(s: _Setup, trs, pl, b_rad, areas, disc, notes, w) -> dict | None:
    """Saturn's ring term of one target, or None (no rings, or not Saturn).

    rho_H, rho_R: the hidden disc area and the rings' emitting area over the disc area
    (:func:`saturn_ring_areas_km2`, weighted as the transits are); T_ring ~ N(mu, sd)
    truncated to >= 0 at ``ring_frequency_ghz`` (``constants.SATURN_RING_TB_K``), own
    Sobol stream (seed [seed, 3]).
    """
    o = s.opts
    on = o["rings"]
    if on is None:
        on = any(s.draws[t.file].meta.get("rings") for t in trs)
    if not on or pl != "saturn":
        return None
    if any(b is None for b in b_rad):
        notes.append(
            f"{pl}: rings asked for, but the ring opening angle B is unknown: no ring term"
        )
        return None
    if disc == "paper":
        notes.append(f"{pl}: the ring term with the paper's disc pi R_eq^2 (use disc projected)")
    from scipy.stats import qmc

    hid = [saturn_ring_areas_km2(b) for b in b_rad]
    rho_h = sum(wt * h[0] / a for wt, h, a in zip(w, hid, areas, strict=True))
    rho_r = sum(wt * h[1] / a for wt, h, a in zip(w, hid, areas, strict=True))
    mu, sd = SATURN_RING_TB_K[o["ring_frequency_ghz"]]
    sims = sorted({v for t in trs for v in s.draws[t.file].meta.get("sim_ring_t_b_k") or ()})
    if sims and any(abs(v - mu) > 1e-9 for v in sims):
        notes.append(
            f"{pl}: the data were simulated with T_ring = {', '.join(f'{v:g}' for v in sims)} K, "
            f"the ring model at ring_frequency_ghz = {o['ring_frequency_ghz']:g} is "
            f"{mu:g} +- {sd:.2g} K: set ring_frequency_ghz to the data's band"
        )
    draws = np.full(s.n, mu)
    if "rings" not in s.off and sd > 0:
        u = qmc.Sobol(_RING_DIM + 1, scramble=True, seed=np.random.default_rng([o["seed"], 3]))
        u = u.random_base2(int(math.log2(s.n)))[:, _RING_DIM]  # its own dimension
        draws = mu + sd * _normal_from_uniform(u, -mu / sd)
    return {
        "t_ring": mu,
        "t_ring_sd": sd,
        "frequency_ghz": o["ring_frequency_ghz"],
        "rho_hidden": rho_h,
        "rho_ring": rho_r,
        "rho_hidden_each": [h[0] / a for h, a in zip(hid, areas, strict=True)],
        "rho_ring_each": [h[1] / a for h, a in zip(hid, areas, strict=True)],
        "draws": draws,
        "input": f"T_ring = {mu:g} +- {sd:.2g} K ({o['ring_frequency_ghz']:g} GHz); hides "
        f"{100 * rho_h:.1f} %, emits from {100 * rho_r:.1f} % of the disc area",
    }


def _comparisons(p_data, median_k: float, sd_k: float, presets) -> list[dict]:
    out = []
    for pre in presets:
        if pre == "paper":
            ref, err, label = p_data.t_b_paper_k, 0.0, "paper (assumed)"
        else:
            ref, err, label = (
                p_data.t_b_planck_k,
                p_data.t_b_planck_err_k,
                "Planck-LFI (Maris et al. 2021)",
            )
        comb = math.hypot(sd_k, err)
        out.append(
            {
                "preset": pre,
                "label": label,
                "t_b_k": ref,
                "error_k": err,
                "difference_k": median_k - ref,
                "n_sigma": (median_k - ref) / comb if comb > 0 else math.inf,
            }
        )
    return out


def tb_budget(
    draws: Sequence[BeamDraws],
    *,
    calibration: float = DEFAULTS["calibration"],
    calibration_factor: float = DEFAULTS["calibration_factor"],
    sidelobe_fraction: float | None = DEFAULTS["sidelobe_fraction"],
    sidelobe_rel_error: float = DEFAULTS["sidelobe_rel_error"],
    radius_error_scale: float = DEFAULTS["radius_error_scale"],
    distance_error_km: float | None = DEFAULTS["distance_error_km"],
    disc: str | None = DEFAULTS["disc"],
    same_tb: bool = DEFAULTS["same_tb"],
    exclude: Sequence[str] = DEFAULTS["exclude"],
    presets: Sequence[str] = DEFAULTS["presets"],
    n_mc: int = DEFAULTS["n_mc"],
    seed: int = DEFAULTS["seed"],
    calibration_scope: str = DEFAULTS["calibration_scope"],
    rings: bool | None = DEFAULTS["rings"],
    ring_frequency_ghz: float = DEFAULTS["ring_frequency_ghz"],
) -> dict:
    """T_b posterior and error budget of every transit (and of each planet, ``same_tb``).

    Parameters
    ----------
    draws : sequence of BeamDraws
        One entry per posterior (file); transits of one entry share its draws.
    calibration : float
        1-sigma relative error of the temperature scale: c ~ N(calibration_factor,
        (calibration * calibration_factor)^2), truncated to c > 0. Common to all
        transits and planets.
    calibration_factor : float
        Central calibration correction c (1: the data's scale is right).
    sidelobe_fraction, sidelobe_rel_error : float
        f_sl ~ N(f, (rel f)^2) truncated to [0, 1): the power outside the main
        beam. Common to all transits. ``sidelobe_fraction`` None (the default)
        takes it from the beam model the data name (a grid or physical-optics beam:
        :mod:`beaminfer.beams.sidelobe`, with the model's error replacing
        ``sidelobe_rel_error``), else the fraction the data record (the simulated
        ``beam.sidelobe_fraction``), else :data:`ASSUMED_SIDELOBE_FRACTION`; a note says
        which.
    radius_error_scale : float
        Multiplies the radius errors of :mod:`beaminfer.constants` (0: off).
    distance_error_km : float or None
        1-sigma error of <d>; None takes the ephemeris's figure
        (:data:`EPHEMERIS_DISTANCE_ERR_KM`). Common to all transits of a planet.
    disc : {"oblate", "paper"} or None
        Disc area convention; None follows the posterior (oblate when unknown).
    same_tb : bool
        Also combine all transits of each planet into one T_b (the planet's T_b
        the same at each): the inverse-covariance weighted mean of the transits'
        beam terms, with the common sources not averaged down.
    exclude : sequence of str
        Sources (of :data:`SOURCES`) held at their central values.
    presets : sequence of {"paper", "planck"}
        Reference T_b values to compare with.
    n_mc : int
        Monte Carlo draws, rounded up to a power of two (scrambled Sobol points
        for the independent sources; the posterior draws are cycled through evenly).
    seed : int
        Seed of the Monte Carlo; each source has its own stream, so excluding
        one leaves the draws of the others unchanged.
    calibration_scope : {"channel", "radiometer"}
        ``"channel"``: one calibration error common to every transit; ``"radiometer"``:
        one per radiometer (``BeamDraws.radiometers``), common to all its transits,
        independent between radiometers. Neither is averaged down over transits.
    rings : bool or None
        Saturn's rings (:func:`saturn_ring_areas_km2`): T_disc = (T_eff A - T_ring R) /
        (A - H), the ring brightness's uncertainty as its own share ("rings"). None: as
        the data (the TOD's ``rings``).
    ring_frequency_ghz : float
        The band of the ring brightness (a key of ``constants.SATURN_RING_TB_K``).

    Returns
    -------
    dict
        ``inputs``, ``posteriors``, ``targets`` (one per transit, then the combined
        ones), ``notes``; the T_b draws of each target under ``_t_b_draws``.
    """
    draws = list(draws)
    sidelobe_fraction, fsl_note, fsl_rel = _sidelobe_default(draws, sidelobe_fraction)
    if fsl_rel is not None:  # f_sl from the beam model: its error from the model too
        sidelobe_rel_error = fsl_rel
    opts = {
        "calibration": calibration,
        "calibration_factor": calibration_factor,
        "sidelobe_fraction": sidelobe_fraction,
        "sidelobe_rel_error": sidelobe_rel_error,
        "radius_error_scale": radius_error_scale,
        "distance_error_km": distance_error_km,
        "disc": disc,
        "same_tb": bool(same_tb),
        "exclude": list(exclude),
        "presets": list(presets),
        "n_mc": n_mc,
        "seed": seed,
        "calibration_scope": calibration_scope,
        "rings": rings,
        "ring_frequency_ghz": ring_frequency_ghz,
    }
    _check_options(opts)
    if not draws:
        raise BudgetError("no posterior given")
    for d in draws:
        if not isinstance(d, BeamDraws):
            raise BudgetError(f"expected BeamDraws, got {type(d).__name__}")
    transits = []
    for f, d in enumerate(draws):
        truth = d.meta.get("truth_t_b_k") or (math.nan,) * d.n_transits
        b_sub = d.sub_latitude_deg or (None,) * d.n_transits
        for k in range(d.n_transits):
            transits.append(
                _Transit(
                    f,
                    k,
                    d.events[k],
                    d.planets[k],
                    d.mean_distance_km[k],
                    d.disc,
                    float(truth[k]),
                    b_sub[k],
                    _radiometers(d)[k],
                )
            )
    notes = ([fsl_note] if fsl_note else []) + _notes(draws, opts)
    groups = [[t] for t in transits]
    if same_tb:
        for pl in dict.fromkeys(t.planet for t in transits):
            members = [t for t in transits if t.planet == pl]
            if len(members) > 1:
                groups.append(members)
            else:
                notes.append(f"same_tb: {pl} has one transit only; nothing to combine")
    setup = _setup(draws, opts)
    targets = [_target_budget(setup, trs, notes) for trs in groups]
    return {
        **version_record(),
        "formula": "T_b = c r_k <d>^2 Omega_main / ((1 - f_sl) A), Omega_main = 2 pi "
        "sigma_+ sigma_- <1/z> (the sphere integral; the plane one, 2 pi sigma^2, recorded "
        "beside it), A = pi R_eq R_pol'(B) (projected), pi R_eq R_pol (oblate) or pi R_eq^2 "
        "(paper)",
        "share_definition": "share_s = var(delta_s) / var(ln T_b), delta_s the ln-T_b term of "
        "source s with the others at their central values; residual = 1 - sum of shares",
        "inputs": {**opts, "n_mc_used": setup.n},
        "posteriors": [_posterior_entry(d) for d in draws],
        "targets": targets,
        "notes": notes,
    }


def _sidelobe_default(draws: list, given: float | None) -> tuple:
    """f_sl: the one given, else the beam model's, else the recorded one; a note says which.

    Returns (f_sl, note, relative error or None); the error is the beam model's when f_sl
    comes from it (:mod:`beaminfer.beams.sidelobe`), else None (the option's).
    """
    if given is not None:
        return given, None, None

    models = [d.meta.get("beam_model") for d in draws if isinstance(d, BeamDraws)]
    if models and models[0] is not None and all(m == models[0] for m in models):
        try:
            res = sidelobe_from_beam_model(models[0])
        except (SidelobeError, BeamInferError) as exc:
            skipped = f"f_sl from the beam model failed ({exc}); "
        else:
            return (
                res.f_sl,
                f"f_sl = {res.f_sl:.3g} +- {res.f_sl_err:.2g} from the beam model "
                f"{res.source} (main beam: {res.boundary})",
                res.rel_err,
            )
    else:
        skipped = ""
    recorded = {d.meta.get("sim_sidelobe_fraction") for d in draws if isinstance(d, BeamDraws)}
    if len(recorded) == 1 and None not in recorded:
        f = float(recorded.pop())
        return (
            f,
            skipped + f"f_sl = {f:g} from the data (the simulated beam.sidelobe_fraction)",
            None,
        )
    f = ASSUMED_SIDELOBE_FRACTION
    return (
        f,
        skipped + f"f_sl = {f:g} assumed: the data record no (or no single) sidelobe fraction; "
        "pass sidelobe_fraction (--sidelobe-fraction) for your beam",
        None,
    )


def _posterior_entry(d: BeamDraws) -> dict:
    truth = d.meta.get("truth_t_b_k")
    return {
        "path": d.label,
        "n_draws": d.n_draws,
        "events": list(d.events),
        "planets": list(d.planets),
        "disc": d.disc,
        "mean_distance_km": list(d.mean_distance_km),
        **{k: v for k, v in d.meta.items() if k != "truth_t_b_k"},
        "truth_t_b_k": [v if math.isfinite(v) else None for v in truth] if truth else None,
    }


def budget_from_posteriors(paths, **options) -> dict:
    """Read posterior files and run :func:`tb_budget`; records each file's SHA-256."""
    paths = [Path(p) for p in ([paths] if isinstance(paths, str | Path) else paths)]
    if not paths:
        raise BudgetError("no posterior file given")
    seen = set()
    for p in paths:
        key = p.resolve()
        if key in seen:
            raise BudgetError(f"posterior file given twice: {p}")
        seen.add(key)
    draws = [draws_from_posterior(p) for p in paths]
    result = tb_budget(draws, **options)
    for entry, p in zip(result["posteriors"], paths, strict=True):
        entry["sha256"] = sha256_file(p)
    return result
