"""Beam posterior draws for the budget: reading posterior files, or a Laplace approximation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.beams import registry, shapelets
from beaminfer.beams.sidelobe import beam_model_from_tod_attrs
from beaminfer.config.scenario import embedded_scenario
from beaminfer.constants import PLANETS, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.formats.posterior import PosteriorError, attr_list, input_files, read_posterior
from beaminfer.formats.tod import read_tod
from beaminfer.infer.params import reported
from beaminfer.instrument.planet_disc import DISCS, disc_area_km2
from beaminfer.instrument.solid_angle import gaussian_sphere_factor

__all__ = [
    "DISCS",
    "BeamDraws",
    "draws_from_posterior",
    "hermite_factors",
    "laplace_draws",
    "sphere_factor",
]


def sphere_factor(sigma_arcmin, x_star, y_star, r=1.0, eps_deg=0.0) -> np.ndarray:
    """Omega_sphere / Omega_plane of Eq. 1 per posterior draw (arrays broadcast).

    Parameters
    ----------
    sigma_arcmin, x_star, y_star, r, eps_deg : array_like
        Draws of the reported beam parameters (r = 1, eps = 0: the circular beam).

    Returns
    -------
    numpy.ndarray
        :func:`beaminfer.instrument.solid_angle.gaussian_sphere_factor` of each draw.
    """
    sig = np.asarray(sigma_arcmin, float) * RAD_PER_ARCMIN
    root_r = np.sqrt(np.asarray(r, float))
    return np.broadcast_to(
        gaussian_sphere_factor(sig * root_r, sig / root_r, np.radians(eps_deg), x_star, y_star),
        sig.shape,
    ).copy()


def hermite_factors(draws: dict, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Sphere / plane and plane / (2 pi sigma^2) solid-angle factors of hermite draws.

    Parameters
    ----------
    draws : dict
        Flat arrays per draw: ``sigma_arcmin``, ``g1``, ``g2``, ``x_star``, ``y_star``
        and every ``a<i><j>`` of the order (and ``wing<k>`` of a ``hermite<n>w`` model).
    order : int
        The Gauss-Hermite order n of the ``hermite<n>`` model.

    Returns
    -------
    tuple of numpy.ndarray
        (Omega_sphere / Omega_plane, Omega_plane / (2 pi sigma^2)) of each draw, from
        :func:`beaminfer.beams.shapelets.sphere_solid_angle_sr` (quadrature of the
        model beam on the sphere).
    """
    sig = np.asarray(draws["sigma_arcmin"], float) * RAD_PER_ARCMIN
    coeffs = shapelets.shape_coefficients(draws, order)
    sphere, plane = shapelets.sphere_solid_angle_sr(
        sig, draws["g1"], draws["g2"], draws["x_star"], draws["y_star"], coeffs, order
    )
    return sphere / plane, plane / (2.0 * math.pi * sig**2)


@dataclass(frozen=True)
class BeamDraws:
    """Posterior draws of one beam fit and the metadata of its transits.

    Parameters
    ----------
    sigma_arcmin : (n,) array
        Draws of sigma = sqrt(sigma_+ sigma_-).
    r_k_mk : (n, n_transits) array
        Draws of r_k, jointly with ``sigma_arcmin`` (one column per transit).
    events, planets, mean_distance_km : sequences, one entry per transit
    disc : {"projected", "oblate", "paper"} or None
        The disc convention the data (simulation) used, None when unknown.
    label : str
        The file the draws come from, or a name.
    meta : dict
        ``truth_t_b_k`` (per transit, NaN unknown), ``sim_sidelobe_fraction``,
        ``ephemeris``, ``model``: what a simulation recorded, when known.
    sphere_factor : (n,) array or None
        Omega_sphere / Omega_plane of each draw (:func:`sphere_factor`, from its beam
        centre and shape); None: unknown, the budget uses the plane integral and says so.
    plane_factor : (n,) array or None
        Omega_plane / (2 pi sigma^2) of each draw: the Gauss-Hermite series' change of the
        plane integral (``hermite<n>`` models, :func:`hermite_factors`); None: 1.
    sub_latitude_deg : sequence or None
        Sub-spacecraft latitude B of each transit (deg; None entries unknown), for
        the projected disc.
    radiometers : sequence or None
        The radiometer of each transit (None: one radiometer for all), for the
        calibration error common to a radiometer (``calibration_scope``).
    """

    sigma_arcmin: np.ndarray
    r_k_mk: np.ndarray
    events: tuple
    planets: tuple
    mean_distance_km: tuple
    disc: str | None = None
    label: str = ""
    meta: dict = field(default_factory=dict)
    sphere_factor: np.ndarray | None = None
    plane_factor: np.ndarray | None = None
    sub_latitude_deg: tuple | None = None
    radiometers: tuple | None = None

    def __post_init__(self):
        sig = np.asarray(self.sigma_arcmin, dtype=float).ravel()
        rk = np.asarray(self.r_k_mk, dtype=float)
        rk = rk[:, None] if rk.ndim == 1 else rk
        where = self.label or "beam draws"
        if rk.ndim != 2 or rk.shape[0] != sig.size:
            raise PosteriorError(
                f"{where}: r_k_mk has shape {rk.shape}, expected ({sig.size}, n_transits)"
            )
        n_t = rk.shape[1]
        for name in ("events", "planets", "mean_distance_km"):
            if len(getattr(self, name)) != n_t:
                raise PosteriorError(
                    f"{where}: {len(getattr(self, name))} {name} for {n_t} transit(s) in r_k_mk"
                )
        if sig.size < 2:
            raise PosteriorError(f"{where}: need at least 2 posterior draws, got {sig.size}")
        if not (np.all(np.isfinite(sig)) and np.all(sig > 0)):
            raise PosteriorError(f"{where}: sigma_arcmin draws must be finite and > 0")
        if not (np.all(np.isfinite(rk)) and np.all(rk > 0)):
            raise PosteriorError(f"{where}: r_k_mk draws must be finite and > 0")
        for d in self.mean_distance_km:
            if not (math.isfinite(float(d)) and float(d) > 0):
                raise PosteriorError(f"{where}: mean_distance_km must be > 0, got {d}")
        for p in self.planets:
            if str(p).lower() not in PLANETS:
                raise PosteriorError(f"{where}: unknown planet {p!r} (known: {sorted(PLANETS)})")
        if self.disc not in (None, *DISCS):
            raise PosteriorError(f"{where}: disc must be one of {DISCS}, got {self.disc!r}")
        if self.sphere_factor is not None:
            fac = np.asarray(self.sphere_factor, dtype=float).ravel()
            if fac.shape != sig.shape or not np.all(np.isfinite(fac) & (fac >= 1.0)):
                raise PosteriorError(
                    f"{where}: sphere_factor must be one finite value >= 1 per draw"
                )
            object.__setattr__(self, "sphere_factor", fac)
        if self.plane_factor is not None:
            pf = np.asarray(self.plane_factor, dtype=float).ravel()
            if pf.shape != sig.shape or not np.all(np.isfinite(pf) & (pf > 0.0)):
                raise PosteriorError(f"{where}: plane_factor must be one finite value > 0 per draw")
            object.__setattr__(self, "plane_factor", pf)
        for name in ("sub_latitude_deg", "radiometers"):
            v = getattr(self, name)
            if v is not None and len(v) != n_t:
                raise PosteriorError(f"{where}: {len(v)} {name} for {n_t} transit(s)")
        if self.sub_latitude_deg is not None:
            object.__setattr__(
                self,
                "sub_latitude_deg",
                tuple(None if b is None else float(b) for b in self.sub_latitude_deg),
            )
        object.__setattr__(self, "sigma_arcmin", sig)
        object.__setattr__(self, "r_k_mk", rk)
        object.__setattr__(self, "events", tuple(str(e) for e in self.events))
        object.__setattr__(self, "planets", tuple(str(p).lower() for p in self.planets))
        object.__setattr__(self, "mean_distance_km", tuple(float(d) for d in self.mean_distance_km))

    @property
    def n_draws(self) -> int:
        """Number of draws."""
        return self.sigma_arcmin.size

    @property
    def n_transits(self) -> int:
        """Number of transits (columns of ``r_k_mk``)."""
        return self.r_k_mk.shape[1]


# -- reading -------------------------------------------------------------------------------------
def _disc_from_area(planet_name: str, area_km2: float, b_deg=None) -> str | None:
    for disc in DISCS:
        if disc == "projected" and b_deg is None:
            continue
        b = None if b_deg is None else math.radians(b_deg)
        if (
            math.isfinite(area_km2)
            and abs(area_km2 / disc_area_km2(planet_name, disc, b) - 1) < 1e-9
        ):
            return disc
    return None


def _sub_latitude(attrs: dict):
    return float(attrs["sub_latitude_deg"]) if "sub_latitude_deg" in attrs else None


def meta_from_tod_attrs(attrs: dict) -> dict:
    """Truth and conventions a simulated TOD records (empty values when not simulated).

    Parameters
    ----------
    attrs : dict
        The TOD's attributes.

    Returns
    -------
    dict
        ``truth_t_b_k`` (NaN unknown), ``sim_sidelobe_fraction``, ``disc``, ``ephemeris``.
    """
    sc_info = _scenario_info(attrs)
    return {
        "truth_t_b_k": float(attrs["t_b_k"]) if "t_b_k" in attrs else math.nan,
        "sim_sidelobe_fraction": (
            float(attrs["sidelobe_fraction"]) if "sidelobe_fraction" in attrs else None
        ),
        "disc": str(attrs["disc"]) if str(attrs.get("disc", "")) in DISCS else None,
        "ephemeris": sc_info.get("ephemeris"),
        "sub_latitude_deg": _sub_latitude(attrs),
        "radiometer": str(attrs["radiometer"]) if "radiometer" in attrs else None,
        "rings": bool(attrs.get("rings", False)),
        "sim_ring_t_b_k": float(attrs["ring_t_b_k"]) if "ring_t_b_k" in attrs else None,
        "beam_model": beam_model_from_tod_attrs(attrs),
    }


def _sim_ring_t_b_k(attrs_list) -> tuple[float, ...]:
    """The distinct ring T_b (K) the transits were simulated with (sorted; () if none)."""
    vals = {float(a["ring_t_b_k"]) for a in attrs_list if a.get("ring_t_b_k") is not None}
    return tuple(sorted(vals))


def _one_beam_model(models: list):
    """The beam model all transits name (sidelobe.beam_model_from_tod_attrs), else None."""
    first = models[0] if models else None
    return first if first is not None and all(m == first for m in models) else None


def _scenario_info(attrs) -> dict:
    """Ephemeris, disc, sidelobe fraction and T_b of the embedded scenario, if it parses."""
    try:
        sc = embedded_scenario(attrs, "<scenario_toml>")
    except BeamInferError:
        return {}
    if sc is None:
        return {}
    return {
        "ephemeris": sc.mission.ephemeris,
        "disc": sc.targets.disc,
        "sidelobe_fraction": sc.beam.sidelobe_fraction,
        "t_b_k": {p: sc.targets.brightness_k(p) for p in sc.targets.planets},
    }


def _tod_attrs(path: Path | None) -> dict | None:
    if path is None:
        return None
    try:
        return dict(read_tod(path).attrs)
    except BeamInferError:  # an unreadable TOD only loses the truth line
        return None


def draws_from_posterior(path) -> BeamDraws:
    """The beam draws and transit metadata of an ArviZ posterior netCDF file.

    Parameters
    ----------
    path : path-like
        The posterior (:func:`beaminfer.formats.posterior.read_posterior`); its input TODs,
        when found, give the simulation's truth.

    Returns
    -------
    BeamDraws
        The draws of sigma and r_k, with the transits' planets and distances.

    Raises
    ------
    PosteriorError
        The file is missing or unreadable, or lacks ``r_k_mk``, ``sigma_arcmin`` or
        the transit attributes (``planets``, ``mean_distance_km``).
    """
    p = Path(path)
    post = read_posterior(p).posterior
    if "r_k_mk" not in post:
        raise PosteriorError(
            f"{p}: the posterior has no r_k_mk: the T_b budget needs the planet amplitude r_k "
            "(fit with a beaminfer model, which samples log_r_k)"
        )
    if "sigma_arcmin" not in post:
        raise PosteriorError(f"{p}: the posterior has no sigma_arcmin")
    rk = post["r_k_mk"]
    sig = post["sigma_arcmin"]
    for da in (rk, sig):
        if tuple(da.dims[:2]) != ("chain", "draw"):
            raise PosteriorError(f"{p}: {da.name} has dims {da.dims}, expected (chain, draw, ...)")
    n = sig.sizes["chain"] * sig.sizes["draw"]
    a = post.attrs
    for key in ("planets", "mean_distance_km"):
        if key not in a:
            raise PosteriorError(f"{p}: posterior attribute {key!r} missing")
    planets = [str(x) for x in attr_list(a["planets"])]
    events = [str(x) for x in attr_list(a.get("events", planets))]
    dist = [float(x) for x in attr_list(a["mean_distance_km"])]
    areas = [float(x) for x in attr_list(a.get("disc_area_km2", [math.nan] * len(planets)))]
    sc_info = _scenario_info(a)

    tods = [_tod_attrs(f) for f in input_files(a, p.parent)]
    tods = tods if len(tods) == len(planets) else [None] * len(planets)
    truth, sim_fsl, discs, b_sub, radiometers = [], [], [], [], []
    for i, pl in enumerate(planets):
        t = tods[i] or {}
        if pl.lower() not in PLANETS:
            raise PosteriorError(f"{p}: unknown planet {pl!r} (known: {sorted(PLANETS)})")
        truth.append(float(t["t_b_k"]) if "t_b_k" in t else sc_info.get("t_b_k", {}).get(pl))
        sim_fsl.append(t.get("sidelobe_fraction", sc_info.get("sidelobe_fraction")))
        area = areas[i] if i < len(areas) else math.nan
        b_sub.append(_sub_latitude(t))
        radiometers.append(str(t["radiometer"]) if "radiometer" in t else None)
        discs.append(
            _disc_from_area(pl.lower(), area, b_sub[-1])
            or (str(t["disc"]) if str(t.get("disc", "")) in DISCS else None)
            or sc_info.get("disc")
        )
    known = {d for d in discs if d}
    if len(known) > 1:
        raise PosteriorError(f"{p}: transits made with different disc conventions {known}")
    fsl = {float(f) for f in sim_fsl if f is not None}
    meta = {
        "model": str(a.get("model", "")),
        "truth_t_b_k": tuple(math.nan if v is None else float(v) for v in truth),
        "truth_source": "TOD attributes" if any(tods) else ("scenario text" if sc_info else None),
        "sim_sidelobe_fraction": fsl.pop() if len(fsl) == 1 else None,
        "ephemeris": sc_info.get("ephemeris"),
        "seed": int(a["seed"]) if "seed" in a else None,
        "rings": any(bool((t or {}).get("rings", False)) for t in tods),
        "sim_ring_t_b_k": _sim_ring_t_b_k(t or {} for t in tods),
        "beam_model": _one_beam_model([beam_model_from_tod_attrs(t or {}) for t in tods]),
        "posterior_version": str(a.get("beaminfer_version", "")),
    }
    factor = None
    if "x_star" in post and "y_star" in post:
        shape = {k: post[k].values.reshape(n) for k in ("x_star", "y_star") if k in post}
        shape.update({k: post[k].values.reshape(n) for k in ("r", "eps_deg") if k in post})
        factor = sphere_factor(sig.values.reshape(n), **shape)
    order = registry.order_of(str(a.get("model", "")))
    plane_fac = None
    if order and factor is not None:
        flat = {k: post[k].values.reshape(n) for k in ("g1", "g2", "x_star", "y_star")}
        names = shapelets.shape_names(str(a.get("model", "")))
        flat.update({k: post[k].values.reshape(n) for k in names})
        factor, plane_fac = hermite_factors({"sigma_arcmin": sig.values.reshape(n), **flat}, order)
    return BeamDraws(
        sigma_arcmin=sig.values.reshape(n),
        r_k_mk=rk.values.reshape(n, -1),
        events=tuple(events),
        planets=tuple(planets),
        mean_distance_km=tuple(dist),
        disc=known.pop() if known else None,
        label=str(p),
        meta=meta,
        sphere_factor=factor,
        plane_factor=plane_fac,
        sub_latitude_deg=tuple(b_sub),
        radiometers=tuple(radiometers) if any(radiometers) else None,
    )


def laplace_draws(model, map_result: dict, n_draws: int = 4000, seed: int = 0) -> BeamDraws:
    """Beam draws from the Laplace approximation of a MAP fit (``fit_map``).

    theta ~ N(MAP, H^-1) in the natural coordinates (log_sigma, log_r_k, ...):
    the Gaussian approximation of the posterior: close to NUTS for these
    near-Gaussian posteriors, at the cost of one fit.
    """
    vec = np.asarray(map_result["_vec"], dtype=float)
    cov = np.asarray(map_result["_cov"], dtype=float)
    rng = np.random.default_rng(seed)
    chol = np.linalg.cholesky(cov + 1e-300 * np.eye(vec.size))
    theta = vec + rng.standard_normal((n_draws, vec.size)) @ chol.T
    k, idx = 0, {}
    for name, shape in model.layout():
        size = int(np.prod(shape)) if shape else 1
        idx[name] = slice(k, k + size)
        k += size

    metas = [meta_from_tod_attrs(t.attrs) for t in model.transits]
    nat = {name: theta[:, idx[name]].ravel() for name in model.beam_names}
    first = model.transits[0].attrs
    rep = reported(nat, float(first["x_star_nominal"]), float(first["y_star_nominal"]), np)
    sig_draws = rep.pop("sigma_arcmin")
    fac = sphere_factor(
        sig_draws, **{k: rep[k] for k in ("x_star", "y_star", "r", "eps_deg") if k in rep}
    )
    plane_fac = None
    if registry.order_of(model.kind):
        fac, plane_fac = hermite_factors({**nat, **rep, "sigma_arcmin": sig_draws}, model.order)
    radiometers = [m["radiometer"] for m in metas]
    discs = {m["disc"] for m in metas if m["disc"]}
    fsl = {m["sim_sidelobe_fraction"] for m in metas if m["sim_sidelobe_fraction"] is not None}
    return BeamDraws(
        sigma_arcmin=np.exp(theta[:, idx["log_sigma"]]).ravel(),
        r_k_mk=np.exp(theta[:, idx["log_r_k"]]),
        events=tuple(t.event for t in model.transits),
        planets=tuple(t.planet for t in model.transits),
        mean_distance_km=tuple(t.mean_distance_km for t in model.transits),
        disc=discs.pop() if len(discs) == 1 else None,
        label="laplace(" + ", ".join(str(t.path) for t in model.transits) + ")",
        meta={
            "model": model.kind,
            "truth_t_b_k": tuple(m["truth_t_b_k"] for m in metas),
            "truth_source": "TOD attributes",
            "sim_sidelobe_fraction": fsl.pop() if len(fsl) == 1 else None,
            "ephemeris": metas[0]["ephemeris"],
            "approximation": "Laplace (MAP + Gauss-Newton covariance)",
            "rings": any(m["rings"] for m in metas),
            "sim_ring_t_b_k": _sim_ring_t_b_k({"ring_t_b_k": m["sim_ring_t_b_k"]} for m in metas),
            "beam_model": _one_beam_model([m["beam_model"] for m in metas]),
            "seed": seed,
        },
        sphere_factor=fac,
        plane_factor=plane_fac,
        sub_latitude_deg=tuple(m["sub_latitude_deg"] for m in metas),
        radiometers=tuple(radiometers) if any(radiometers) else None,
    )
