"""Beam draws for the window function, read from posterior files through the format layer."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.beams import registry, shapelets, wings
from beaminfer.beams.scenario import scenario_beam
from beaminfer.config.scenario import embedded_scenario
from beaminfer.constants import DESIGN_X_STAR, DESIGN_Y_STAR
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import sha256_file
from beaminfer.formats.posterior import PosteriorError, read_posterior
from beaminfer.formats.tod import read_tod


@dataclass(frozen=True)
class WindowDraws:
    """Posterior draws of the beam parameters, pooled over posterior files.

    Attributes
    ----------
    sigma_arcmin, r, eps_deg, x_star, y_star : numpy.ndarray, shape (n,)
        The draws of Eq. 1 (a circular model's: r = 1, eps = 0; a ``hermite<n>``
        model's: its Gaussian part).
    inputs : tuple of dict
        Per file: ``path``, ``sha256``, ``model``, ``n_draws``.
    attrs : dict
        The first posterior's attributes (its embedded scenario included).
    order : int
        The Gauss-Hermite order n of a ``hermite<n>`` posterior, 0 for a Gaussian one.
    coeffs : dict
        ``a<i><j>`` -> draws, shape (n,), of a ``hermite<n>`` posterior (else empty); a
        ``hermite<n>w`` posterior's also ``wing<k>`` -> draws (the standardised wing
        amplitudes of :mod:`beaminfer.beams.wings`).
    """

    sigma_arcmin: np.ndarray
    r: np.ndarray
    eps_deg: np.ndarray
    x_star: np.ndarray
    y_star: np.ndarray
    inputs: tuple
    attrs: dict
    order: int = 0
    coeffs: dict = field(default_factory=dict)

    @property
    def n_draws(self) -> int:
        """Number of pooled draws."""
        return int(self.sigma_arcmin.size)


def _is_tod(path: Path) -> bool:
    try:
        read_tod(path)
    except BeamInferError:
        return False
    return True


def _flat(post, name: str) -> np.ndarray:
    da = post[name]
    if tuple(da.dims) != ("chain", "draw"):
        raise PosteriorError(f"{name} has dims {da.dims}, expected (chain, draw)")
    return np.asarray(da.values, dtype=np.float64).reshape(-1)


def _beam_draws(post, label) -> tuple[dict, int]:
    """The beam draws of one posterior group (flattened over chains) and its hermite order.

    Parameters
    ----------
    post : xarray.Dataset
        The ``posterior`` group.
    label : object
        What error messages name (the file).

    Returns
    -------
    tuple
        (draws by name, Gauss-Hermite order or 0).
    """
    model = str(post.attrs.get("model", ""))
    order = _hermite_order(label, post, model)
    if "sigma_arcmin" not in post:
        raise PosteriorError(f"{label}: the posterior has no sigma_arcmin draws")
    try:
        d = {"sigma_arcmin": _flat(post, "sigma_arcmin")}
        has = [k for k in ("r", "eps_deg") if k in post]
        if len(has) == 2:
            d["r"], d["eps_deg"] = _flat(post, "r"), _flat(post, "eps_deg")
        elif model == "circular" and not has:
            d["r"], d["eps_deg"] = np.ones_like(d["sigma_arcmin"]), np.zeros_like(d["sigma_arcmin"])
        else:
            raise PosteriorError(
                f"the posterior (model {model or 'unknown'!r}) has no r and eps_deg draws: "
                "an elliptical beam needs both (a circular one: model = 'circular')"
            )
        for k, nominal, design in (
            ("x_star", "x_star_nominal", DESIGN_X_STAR),
            ("y_star", "y_star_nominal", DESIGN_Y_STAR),
        ):
            centre = float(post.attrs.get(nominal, design))
            d[k] = _flat(post, k) if k in post else np.full_like(d["sigma_arcmin"], centre)
        for name in shapelets.coefficient_names(order) + _wing_names(label, post, model):
            d[name] = _flat(post, name)
    except PosteriorError as exc:
        raise PosteriorError(f"{label}: {exc}") from None
    bad = [k for k, v in d.items() if not np.all(np.isfinite(v))]
    if bad or not np.all(d["sigma_arcmin"] > 0) or not np.all(d["r"] > 0):
        raise PosteriorError(f"{label}: non-finite or non-positive beam draws ({bad or 'sigma/r'})")
    if d["sigma_arcmin"].size < 2:
        raise PosteriorError(f"{label}: need at least 2 posterior draws")
    return d, order


def _one(path: Path) -> tuple[dict, dict]:
    try:
        idata = read_posterior(path)
    except PosteriorError:
        if path.is_file() and _is_tod(path):
            raise PosteriorError(
                f"{path}: this is a TOD, not a posterior: sample it first "
                "(beaminfer sample TOD --out DIR) and pass the posterior.nc"
            ) from None
        raise
    d, order = _beam_draws(idata.posterior, path)
    record = {
        "path": str(path),
        "sha256": sha256_file(path),
        "model": str(idata.posterior.attrs.get("model", "")),
        "n_draws": int(d["sigma_arcmin"].size),
    }
    return d, {"record": record, "attrs": dict(idata.posterior.attrs), "order": order}


def _hermite_order(path, post, model: str) -> int:
    """The Gauss-Hermite order of a posterior (0: Gaussian), its coefficients all present."""
    names = sorted(str(k) for k in post.data_vars if re.fullmatch(r"a\d\d", str(k)))
    order = registry.order_of(model)
    if not order and not names:
        return 0
    if not order:
        order = max(sum(shapelets.mode_of(k)) for k in names)
        if model:
            raise PosteriorError(
                f"{path}: a {model!r} posterior with Gauss-Hermite coefficients {names}: "
                "the model and its parameters disagree"
            )
    want = sorted(shapelets.coefficient_names(order))
    if not registry.MIN_ORDER <= order <= registry.MAX_ORDER or names != want:
        missing = sorted(set(want) - set(names)) or sorted(set(names) - set(want))
        raise PosteriorError(
            f"{path}: a Gauss-Hermite posterior of order {order} needs the coefficients "
            f"a<i><j> with {registry.MIN_ORDER} <= i + j <= {order}: missing or extra {missing}"
        )
    return order


def _wing_names(path, post, model: str) -> tuple[str, ...]:
    """The wing parameters of a posterior: all of them for a ``hermite<n>w`` model, else none."""
    found = tuple(str(k) for k in post.data_vars if re.fullmatch(r"wing\d+", str(k)))
    if registry.has_wings(model):
        missing = [k for k in wings.NAMES if k not in found]
        extra = sorted(set(found) - set(wings.NAMES))
        if missing or extra:
            raise PosteriorError(
                f"{path}: a {model} posterior needs the wing amplitudes "
                f"{', '.join(wings.NAMES)}: missing or extra {missing or extra}"
            )
        return wings.NAMES
    if found:
        raise PosteriorError(
            f"{path}: a {model or 'unknown'!r} posterior with wing amplitudes {sorted(found)}: "
            "only the hermite<n>w models have them"
        )
    return ()


def read_window_draws(paths) -> WindowDraws:
    """The beam draws of one or more posterior files, pooled.

    Several files are read as runs of the same beam fit (chains sampled in separate
    jobs, say): their draws are pooled with equal weight per draw. They must share
    their model.

    Parameters
    ----------
    paths : sequence of path-like
        ArviZ posterior netCDF files (:func:`beaminfer.formats.posterior.read_posterior`).

    Returns
    -------
    WindowDraws
        The pooled draws and the inputs' records.

    Raises
    ------
    PosteriorError
        No file, a missing or unreadable file, a TOD instead of a posterior, a
        posterior without sigma_arcmin (or r and eps_deg for an elliptical model), a
        ``hermite<n>`` posterior without all its coefficients, or files of different
        models.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise PosteriorError("no posterior file given")
    parts = [_one(p) for p in paths]
    models = {info["record"]["model"] for _, info in parts}
    if len(models) > 1:
        raise PosteriorError(
            f"posteriors of different models {sorted(models)}: pass one beam fit at a time"
        )
    cat = {k: np.concatenate([d[k] for d, _ in parts]) for k in parts[0][0]}
    order = parts[0][1]["order"]
    coeffs = shapelets.shape_coefficients(cat, order) if order else {}
    for k in coeffs:
        cat.pop(k)
    return WindowDraws(
        **cat,
        inputs=tuple(info["record"] for _, info in parts),
        attrs=parts[0][1]["attrs"],
        order=order,
        coeffs=coeffs,
    )


def posterior_draws(idata, label: str = "posterior") -> WindowDraws:
    """The beam draws of one posterior already in memory (no file: ``inputs`` has no sha256).

    Parameters
    ----------
    idata : arviz.InferenceData
        A beam posterior (``beaminfer sample``, or a Laplace approximation of a fit).
    label : str
        What error messages and ``inputs`` name it by.

    Returns
    -------
    WindowDraws
        Its draws, as :func:`read_window_draws` would give for its file.

    Raises
    ------
    PosteriorError
        The checks of :func:`read_window_draws` on one posterior.
    """
    post = idata.posterior
    d, order = _beam_draws(post, label)
    coeffs = shapelets.shape_coefficients(d, order) if order else {}
    for k in coeffs:
        d.pop(k)
    record = {"path": label, "model": str(post.attrs.get("model", "")), "n_draws": d["r"].size}
    return WindowDraws(**d, inputs=(record,), attrs=dict(post.attrs), order=order, coeffs=coeffs)


def input_beam(attrs) -> tuple[object | None, str]:
    """The simulated (true) beam a posterior's embedded scenario describes, where known.

    Parameters
    ----------
    attrs : mapping
        The posterior's attributes (``scenario_toml``).

    Returns
    -------
    tuple
        ``(beam, note)``: a :class:`~beaminfer.instrument.beams.GaussianBeam` or a
        :class:`~beaminfer.instrument.grid_beam.GridBeam` (None when no scenario is
        embedded or its grid file cannot be found), and a line saying where it came from.
    """
    try:
        sc = embedded_scenario(attrs, "<posterior scenario>")
    except BeamInferError as exc:
        return None, f"embedded scenario unreadable: {exc}"
    if sc is None:
        return None, "no scenario embedded: the true beam is unknown"
    b = sc.beam
    if b.kind == "gaussian":
        return scenario_beam(sc), f"scenario {sc.name!r}: Gaussian beam (closed form)"
    try:
        return scenario_beam(sc), f"scenario {sc.name!r}: grid beam {b.grid_file} (transform)"
    except BeamInferError as exc:
        found = _grid_from_tods(sc, attrs)
        if found is not None:
            return found
        return None, f"scenario {sc.name!r}: grid beam not loaded ({exc})"


def _grid_from_tods(sc, attrs) -> tuple[object, str] | None:
    """The grid beam from the sampled TODs' record of it (``grid_source``, ``grid_sha256``).

    The embedded scenario names its grid file relative to the scenario's folder, which the
    embedded text has lost; the TODs the posterior was sampled from record the file's
    absolute path and checksum. Used only when that file is still there, unchanged.
    """
    files = attrs.get("files", [])
    for tod in [files] if isinstance(files, str) else list(files):
        try:
            tattrs = read_tod(Path(str(tod))).attrs
        except (BeamInferError, OSError):
            continue
        src, sha = str(tattrs.get("grid_source", "")), str(tattrs.get("grid_sha256", ""))
        if not src or not sha or not Path(src).is_file() or sha256_file(src) != sha:
            continue
        moved = dataclasses.replace(sc, beam=dataclasses.replace(sc.beam, grid_file=src))
        try:
            beam = scenario_beam(moved)
        except BeamInferError:
            continue
        return beam, f"scenario {sc.name!r}: grid beam {src} (the TOD's record, sha256 checked)"
    return None
