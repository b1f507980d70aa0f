"""NumPyro models of planet transits (paper Sect. 3.1): elliptical and circular beams,
optional hierarchical pointing offsets, joint fits of several transits.

All priors are Gaussian in the natural coordinates of :mod:`.params`:

- ``dx_arcmin, dy_arcmin ~ N(mu, centroid_sd_arcmin)``, mu from the design
  centroid (``priors.centroid_x_star``/``y_star``; NaN = the TOD's nominal);
- ``log_sigma ~ N(ln sigma_median_arcmin, sigma_log_sd)``;
- ``g1, g2 ~ N(0, ln_r_sd)`` (elliptical and hermite models);
- ``a<i><j> ~ N(0, tau_{i+j})`` (``hermite<n>`` models: the Gauss-Hermite coefficients
  of :mod:`.shapelets`, tau shrinking with the order);
- ``wing<k> ~ N(0, 1)`` (``hermite<n>w`` models: the wing amplitudes of :mod:`.wings`,
  standardised: c_k = WING_SD wing<k>, WING_SD the -25 dB level);
- ``log_r_k[t] ~ N(ln r_k_design[t], r_k_log_sd)``, r_k_design from the planet's
  reference T_b, the TOD's disc area and mean distance, and 2 pi sigma_median^2;
- pointing model: ``offset[t] (n_rings, 2) ~ N(0, pointing_scale_arcmin)`` per
  spin-axis component and ring.

The noise model (``noise``): ``white`` (each sample N(model, sigma^2), independent) or
``correlated`` (white plus the TOD's 1/f noise, its parameters fixed, docs/noise.md):
in ring mode each ring's samples are one Gaussian block whose inverse Cholesky factor
is precomputed (:func:`beaminfer.infer.noise_cov.ring_whiteners`), optionally with a
per-ring baseline offset marginalised (``noise_offset_sd_mk`` > 0); at the full rate
(every circle, imported) the whole series is one Gaussian with the O(N) celerite
factorisation of :mod:`beaminfer.infer.quasisep` (chi2, the exact MAP), and the MAP fit
and the sampler take each planet crossing conditioned on its off-beam context
(:mod:`beaminfer.infer.noise_crossings`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist

from beaminfer.beams import registry, shapelets, wings
from beaminfer.config.scenario import Priors
from beaminfer.constants import PLANETS, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.formats.tod import TransitData
from beaminfer.infer import noise_cov, noise_crossings
from beaminfer.infer.params import BEAM_NAMES, GAUSSIAN_NAMES, reported
from beaminfer.infer.physics import transit_model

MODELS = tuple(BEAM_NAMES)
#: The sampler's likelihood arrays are padded to a multiple of this many samples.
PAD_TO = 512


@dataclass(frozen=True)
class PriorSpec:
    """Means and standard deviations of every natural parameter's Gaussian prior."""

    mean: dict
    sd: dict


@dataclass(frozen=True, eq=False)
class BeamModel:
    """A model choice bound to its data: the likelihood, priors and parameter layout.

    Frozen: :meth:`whiten` returns a new model, this one is left as it was.

    Parameters
    ----------
    kind : str
        ``"elliptical"``, ``"circular"``, ``"hermite<n>"`` or ``"hermite<n>w"`` (see
        :data:`MODELS`).
    transits : list of TransitData
        The transits fitted jointly (one beam, one planet).
    priors : Priors
        The scenario's ``[priors]``.
    pointing : bool
        Fit per-ring spin-axis offsets (hierarchical pointing model).
    smearing : bool
        Average the beam over each sample's rotation (``smear_nodes_n`` nodes).
    smear_nodes_n : int
        Nodes of the smearing average.
    whitening : tuple or None
        ``(centre, L, loc_z, prior_tril_z)``: the sampler draws z with
        theta = centre + L z (set by :meth:`whiten`); None samples theta itself.
    likelihood_arrays : list of dict or None
        The per-transit arrays the sampler's likelihood uses (pruned and padded by
        :meth:`whiten`); None: all samples (:attr:`arrays`).
    noise : {"white", "correlated", "auto"}
        The noise model; ``"auto"``: correlated where a transit's f_knee > 0.
    noise_specs : tuple of NoiseSpec or None
        The fixed noise parameters of each transit; None: from the TODs' attributes
        (:func:`~beaminfer.infer.noise_cov.noise_spec`).
    noise_offset_sd_mk : float
        Correlated ring mode: prior sd (mK) of a per-ring baseline offset,
        marginalised analytically (0: no offset).
    """

    kind: str
    transits: list[TransitData]
    priors: Priors = field(default_factory=Priors)
    pointing: bool = False
    smearing: bool = False
    smear_nodes_n: int = 5
    whitening: tuple | None = None
    likelihood_arrays: list[dict] | None = None
    noise: str = "white"
    noise_specs: tuple | None = None
    noise_offset_sd_mk: float = 0.0
    #: the precomputed factors of every transit's full arrays (set once, kept by replace)
    noise_factors: tuple | None = field(default=None, repr=False)
    x_star_nominal: float = field(init=False)
    y_star_nominal: float = field(init=False)
    #: the per-transit arrays of every (unflagged) sample, as JAX arrays
    arrays: list[dict] = field(init=False, repr=False)
    prior: PriorSpec = field(init=False, repr=False)

    def __post_init__(self):
        if self.kind not in MODELS:
            raise BeamInferError(f"unknown model {self.kind!r}: choose one of {MODELS}")
        if not self.transits:
            raise BeamInferError("no TOD file given")
        for t in self.transits:
            if t.n == 0:
                raise BeamInferError(
                    f"{t.path}: every sample is flagged (flags != 0): no data left to fit"
                )
            for option in ("pointing", "smearing"):
                if getattr(self, option):
                    t.require(option)
        first = self.transits[0]
        derived = {
            "x_star_nominal": float(first.attrs["x_star_nominal"]),
            "y_star_nominal": float(first.attrs["y_star_nominal"]),
            "arrays": [
                {
                    "x_t": jnp.asarray(t.x_t),
                    "y_t": jnp.asarray(t.y_t),
                    "dist_corr": jnp.asarray(t.dist_corr),
                    "ring": jnp.asarray(t.ring),
                    "jac": jnp.asarray(t.jac),
                    "smear": jnp.asarray(t.smear),
                    "obs": jnp.asarray(t.obs_mk),
                    "sigma": t.sigma_mk,
                }
                for t in self.transits
            ],
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)
        self._set_noise()
        object.__setattr__(self, "prior", self._prior_spec())
        if self.likelihood_arrays is None:
            object.__setattr__(self, "likelihood_arrays", self.arrays)

    def _set_noise(self) -> None:
        """Resolve the noise model and, if correlated, add the precomputed factors."""
        specs = self.noise_specs
        if specs is None:
            specs = tuple(noise_cov.noise_spec(t.attrs, t.time_s) for t in self.transits)
        if len(specs) != self.n_transits:
            raise BeamInferError("one noise specification per transit is needed")
        object.__setattr__(self, "noise_specs", tuple(specs))
        object.__setattr__(self, "noise", noise_cov.choose_noise(self.noise, specs))
        if not self.noise_offset_sd_mk >= 0:
            raise BeamInferError("the noise offset sd must be >= 0")
        valid = []
        if self.noise == "correlated":
            factors = self.noise_factors
            if factors is None:
                for t in self.transits:
                    if t.time_s is None:
                        raise BeamInferError(f"{t.path}: no sample times for correlated noise")
                factors = tuple(
                    self._noise_factors(t, spec)
                    for t, spec in zip(self.transits, specs, strict=True)
                )
                object.__setattr__(self, "noise_factors", factors)
            for extra, arr in zip(factors, self.arrays, strict=True):
                arr.update({k: jnp.asarray(v) for k, v in extra.items()})
                mask = extra.get("w_mask")
                valid.append(None if mask is None else np.flatnonzero(mask.ravel() > 0))
        object.__setattr__(self, "_noise_valid", valid)

    def _noise_factors(self, t: TransitData, spec, keep=None) -> dict:
        """The numpy factors of one transit's correlated likelihood (``keep``: pruned)."""
        if not math.isfinite(spec.sample_rate_hz):
            raise BeamInferError(
                f"{t.path}: no 'sample_rate_hz' attribute, which the correlated noise needs"
            )
        if spec.sampling != "ring":  # full rate: every circle, imported, continuous
            if self.noise_offset_sd_mk > 0:
                raise BeamInferError(
                    "per-ring noise offsets are a ring-mode option (every-circle data: "
                    "use the correlated likelihood without offsets)"
                )
            if keep is not None:  # the sampler's: crossings conditioned on their context
                return noise_crossings.crossing_whiteners(spec, t.time_s, keep, t.obs_mk)
            return noise_cov.series_factor(spec, t.time_s)
        return noise_cov.ring_whiteners(
            spec,
            t.time_s,
            t.ring,
            t.n_rings,
            keep=keep,
            fixed_resid=t.obs_mk,
            offset_sd_mk=self.noise_offset_sd_mk,
        )

    def noise_record(self) -> dict:
        """The noise model and its fixed parameters, JSON-able (every output records it)."""
        return {
            "model": self.noise,
            "likelihood": self.noise_likelihood_name(),
            "offset_sd_mk": self.noise_offset_sd_mk,
            "transits": [s.record() for s in self.noise_specs],
        }

    def noise_likelihood_name(self) -> str:
        """The likelihood used, in words (products and reports record it)."""
        if self.noise == "white":
            return "white: independent Gaussian samples"
        if self.noise_specs[0].sampling == "ring":
            return "correlated: per-ring Gaussian blocks"
        return f"correlated: {noise_crossings.NAME} (MAP, sampler), chi2 on the exact O(N) series"

    def noise_line(self) -> str:
        """One line naming the noise model, for tables and reports."""
        if self.noise == "white":
            return "noise: white (independent samples, sigma from the TOD)"
        s = self.noise_specs[0]
        mode = (
            "per-ring blocks"
            if s.sampling == "ring"
            else f"full rate: {noise_crossings.NAME}, chi2 on the O(N) celerite series"
        )
        off = (
            f", per-ring offset sd {self.noise_offset_sd_mk:g} mK"
            if self.noise_offset_sd_mk
            else ""
        )
        return (
            f"noise: correlated ({mode}; sigma {s.sigma_mk:.4g} mK, f_knee {s.f_knee_hz:.4g} Hz, "
            f"slope {s.slope:.3g}, from {s.source}{off})"
        )

    def noise_key(self) -> tuple:
        """What the traced likelihood depends on beyond the white model's structure."""
        if self.noise == "white":
            return ()
        shapes = tuple(
            tuple(sorted((k, tuple(np.shape(v))) for k, v in a.items() if k[:2] in ("w_", "q_")))
            for a in self.likelihood_arrays
        )
        return ("correlated", shapes)

    def noise_loglike(self, arr, resid):
        """The correlated log-likelihood of one transit's residuals (``arr``: its arrays).

        Parameters
        ----------
        arr : dict
            The transit's arrays with the precomputed factors (``w_*`` ring blocks or
            ``q_*`` series factors).
        resid : array
            obs - model at the arrays' samples.

        Returns
        -------
        jax.Array
            The log-likelihood (scalar).
        """
        return jnp.sum(self.noise_loglike_terms(arr, resid)[0])

    def noise_loglike_terms(self, arr, resid):
        """(terms, groups): per-ring (ring mode) or per-sample (series) log-likelihoods.

        In ring mode ``groups`` is None (one term per ring); in every-circle mode the
        terms are the celerite's per-sample conditionals in time order and ``groups``
        their ring index (sum per ring: ln p(ring | earlier samples)).
        """
        if "w_inv" in arr:
            return noise_cov.block_loglike(arr, resid), None
        return noise_cov.series_loglike_terms(arr, resid), arr["ring"][arr["q_order"]]

    def whitened_residuals(self, i: int, arr, resid):
        """Transit ``i``'s residuals whitened by its noise model (length: its samples).

        Parameters
        ----------
        i : int
            The transit.
        arr : dict
            Its full arrays (:attr:`arrays`).
        resid : array
            obs - model.

        Returns
        -------
        jax.Array
            resid / sigma (white), L^-1 resid per ring, or the celerite innovations.
        """
        if self.noise == "white":
            return resid / arr["sigma"]
        if "w_inv" in arr:
            return noise_cov.block_whiten(arr, resid).reshape(-1)[self._noise_valid[i]]
        return noise_cov.series_whiten(arr, resid)

    def whiten(self, centre, cov, prune_below: float = 1e-12, widen: float = 1.3) -> BeamModel:
        """Condition the sampler on a MAP fit, in a new model (the posterior is unchanged).

        The sampler then draws z with theta = centre + L z, L L^T = cov, so it sees
        an O(1), nearly isotropic posterior. Samples where the beam, widened by
        ``widen`` about the MAP centre, stays below ``prune_below`` contribute a
        constant to the log-likelihood for every plausible parameter and are left
        out of the sampler's likelihood (not of chi2 or the stored log-likelihood).

        Parameters
        ----------
        centre : array_like
            The MAP natural parameter vector.
        cov : array_like
            Its covariance (Laplace approximation).
        prune_below : float
            Relative beam response below which a sample leaves the likelihood.
        widen : float
            Factor on the MAP sigma for that test.

        Returns
        -------
        BeamModel
            A new model with ``whitening`` and ``likelihood_arrays`` set.
        """
        centre = np.asarray(centre, dtype=float)
        chol = np.linalg.cholesky(np.asarray(cov) + 1e-300 * np.eye(centre.size))
        mean, sd = self.prior_vectors()
        l_inv = np.linalg.solve(chol, np.eye(centre.size))
        loc_z = l_inv @ (mean - centre)
        prior_tril_z = np.linalg.cholesky((l_inv * sd**2) @ l_inv.T)
        whitening = tuple(jnp.asarray(a) for a in (centre, chol, loc_z, prior_tril_z))
        # the pruning runs in numpy: eager jax ops would each cost a dispatch and a compile
        p = self.unpack(centre)
        # the Gaussian part alone: the Hermite series does not reach below 1e-12 of the peak
        bound = {k: p[k] for k in self.beam_names if k in GAUSSIAN_NAMES}
        bound["log_sigma"] = p["log_sigma"] + np.log(widen)
        likelihood_arrays = []
        for t, arr, spec in zip(self.transits, self.arrays, self.noise_specs, strict=True):
            host = {"x_t": t.x_t, "y_t": t.y_t, "dist_corr": t.dist_corr}
            j = transit_model(bound, host, self.x_star_nominal, self.y_star_nominal, 0.0, xp=np)
            keep = np.flatnonzero(j / t.dist_corr > prune_below)
            # pad to a multiple of PAD_TO samples so that transits of similar size share one
            # compiled sampler; padding repeats a kept sample with dist_corr = 0 and obs = 0,
            # whose model is 0 for any parameter: a constant term
            n_pad = -keep.size % PAD_TO
            idx = np.concatenate([keep, np.full(n_pad, keep[0] if keep.size else 0)])
            pad = np.arange(idx.size) >= keep.size
            sub = {
                "x_t": t.x_t[idx],
                "y_t": t.y_t[idx],
                "dist_corr": np.where(pad, 0.0, t.dist_corr[idx]),
                "ring": t.ring[idx],
                "jac": t.jac[:, idx],
                "smear": t.smear[:, idx],
                "obs": np.where(pad, 0.0, t.obs_mk[idx]),
            }
            if self.noise == "correlated":  # the pruned samples are conditioned on
                try:
                    sub.update(self._noise_factors(t, spec, keep=keep))
                except noise_crossings.CrossingsTooLong:  # in-patch arcs: the whole series
                    likelihood_arrays.append(arr)
                    continue
            sub = {k: jnp.asarray(v) for k, v in sub.items()}
            sub["sigma"] = arr["sigma"]
            likelihood_arrays.append(sub)
        return dataclasses.replace(self, whitening=whitening, likelihood_arrays=likelihood_arrays)

    @cached_property
    def map_objective(self) -> tuple:
        """(residuals, Jacobian) of the MAP fit's objective, functions of the vector alone.

        The normalised data residuals followed by the prior's (theta - mean)/sd, jitted
        once per model with the data as an argument (not folded in as constants), so
        refits do not recompile.
        """
        mean, sd = self.prior_vectors()
        consts = (self.arrays, jnp.asarray(mean), jnp.asarray(sd))

        def residuals(vec, c):
            arrays, mean_j, sd_j = c
            return jnp.concatenate([self.data_residuals(vec, arrays), (vec - mean_j) / sd_j])

        res_j = jax.jit(residuals)
        jac_j = jax.jit(jax.jacfwd(residuals))
        return (lambda v: res_j(v, consts), lambda v: jac_j(v, consts))

    @property
    def n_transits(self) -> int:
        """Number of transits fitted jointly."""
        return len(self.transits)

    @property
    def beam_names(self) -> tuple[str, ...]:
        """The natural beam parameters of this model kind."""
        return BEAM_NAMES[self.kind]

    @property
    def order(self) -> int:
        """The Gauss-Hermite order n of a ``hermite<n>`` model; 0 for a Gaussian one."""
        return registry.order_of(self.kind)

    @property
    def smear_nodes(self):
        """Fractions of a sample averaged over with smearing (None without)."""
        if not self.smearing:
            return None
        n = self.smear_nodes_n
        return tuple((k + 0.5) / n - 0.5 for k in range(n))

    def _prior_spec(self) -> PriorSpec:
        p = self.priors
        cx = p.centroid_x_star if math.isfinite(p.centroid_x_star) else self.x_star_nominal
        cy = p.centroid_y_star if math.isfinite(p.centroid_y_star) else self.y_star_nominal
        mean = {
            "dx_arcmin": (cx - self.x_star_nominal) / RAD_PER_ARCMIN,
            "dy_arcmin": (cy - self.y_star_nominal) / RAD_PER_ARCMIN,
            "log_sigma": math.log(p.sigma_median_arcmin),
            "g1": 0.0,
            "g2": 0.0,
        }
        sd = {
            "dx_arcmin": p.centroid_sd_arcmin,
            "dy_arcmin": p.centroid_sd_arcmin,
            "log_sigma": p.sigma_log_sd,
            "g1": p.ln_r_sd,
            "g2": p.ln_r_sd,
        }
        for name in shapelets.coefficient_names(self.order):
            mean[name] = 0.0
            sd[name] = shapelets.prior_sd(name)
        for name in wings.names_in(self.beam_names):  # the standardised wing amplitudes
            mean[name] = 0.0
            sd[name] = 1.0
        omega = 2.0 * math.pi * (p.sigma_median_arcmin * RAD_PER_ARCMIN) ** 2
        rk = []
        for t in self.transits:
            planet = PLANETS[t.planet]
            area = float(
                t.attrs.get("disc_area_km2", math.pi * planet.radius_eq_km * planet.radius_pol_km)
            )
            rk.append(math.log(1e3 * planet.t_b_paper_k * area / t.mean_distance_km**2 / omega))
        mean["log_r_k"] = np.array(rk)
        sd["log_r_k"] = p.r_k_log_sd
        return PriorSpec(mean, sd)

    # -- the NumPyro model ---------------------------------------------------------------
    def __call__(self, arrays=None, whitening=None):
        """The NumPyro model. Pass ``arrays`` (and ``whitening``) as arguments so that JAX
        traces the data instead of folding it into the compiled program as constants."""
        arrays = self.likelihood_arrays if arrays is None else arrays
        whitening = self.whitening if whitening is None else whitening
        if whitening is not None:
            p = self._whitened_sites(whitening)
            nat = {name: p[name] for name in self.beam_names}
            log_r_k = p["log_r_k"]
        else:
            pm, ps = self.prior.mean, self.prior.sd
            nat = {
                name: numpyro.sample(name, dist.Normal(pm[name], ps[name]))
                for name in self.beam_names
            }
            with numpyro.plate("transit", self.n_transits):
                log_r_k = numpyro.sample(
                    "log_r_k", dist.Normal(jnp.asarray(pm["log_r_k"]), ps["log_r_k"])
                )
        self.deterministics(nat, log_r_k)
        for i, (t, arr) in enumerate(zip(self.transits, arrays, strict=True)):
            offsets = None
            if self.pointing:
                if whitening is not None:
                    off = p[f"offset_{i}"]
                else:
                    off = numpyro.sample(
                        f"offset_{i}",
                        dist.Normal(0.0, self.priors.pointing_scale_arcmin)
                        .expand([t.n_rings, 2])
                        .to_event(2),
                    )
                offsets = off * RAD_PER_ARCMIN
            mu = transit_model(
                nat,
                arr,
                self.x_star_nominal,
                self.y_star_nominal,
                log_r_k[i],
                offsets,
                self.smear_nodes,
            )
            if self.noise == "white":
                numpyro.sample(
                    f"obs_{i}", dist.Normal(mu, arr["sigma"]).to_event(1), obs=arr["obs"]
                )
            else:
                numpyro.factor(f"obs_{i}", self.noise_loglike(arr, arr["obs"] - mu))

    def _whitened_sites(self, whitening) -> dict:
        """theta = c + L z with the same Gaussian prior on theta, mapped to z."""
        centre, chol, loc_z, prior_tril_z = whitening
        z = numpyro.sample("z", dist.MultivariateNormal(loc_z, scale_tril=prior_tril_z))
        p = self.unpack(centre + chol @ z)
        for name, _ in self.layout():
            numpyro.deterministic(name, p[name])
        return p

    def deterministics(self, nat, log_r_k):
        """Record the reported parameters as NumPyro deterministic sites."""
        for name, value in reported(
            {**nat, "log_r_k": log_r_k}, self.x_star_nominal, self.y_star_nominal, jnp
        ).items():
            numpyro.deterministic(name, value)

    # -- flat parameter vectors (MAP fit, Hessian, Fisher) ------------------------------------
    def layout(self) -> list[tuple[str, tuple[int, ...]]]:
        """(name, shape) of each natural parameter, in the flat vector's order."""
        out = [(name, ()) for name in self.beam_names]
        out.append(("log_r_k", (self.n_transits,)))
        if self.pointing:
            out += [(f"offset_{i}", (t.n_rings, 2)) for i, t in enumerate(self.transits)]
        return out

    def unpack(self, vec):
        """Dict of natural parameters of a flat vector (see :meth:`layout`)."""
        out, k = {}, 0
        for name, shape in self.layout():
            size = int(np.prod(shape)) if shape else 1
            out[name] = vec[k] if not shape else vec[k : k + size].reshape(shape)
            k += size
        return out

    def pack(self, params: dict):
        """Flat vector of a dict of natural parameters, the inverse of :meth:`unpack`."""
        parts = [jnp.atleast_1d(jnp.asarray(params[name])).ravel() for name, _ in self.layout()]
        return jnp.concatenate(parts)

    @property
    def n_params(self) -> int:
        """Length of the flat natural parameter vector."""
        return sum(int(np.prod(s)) if s else 1 for _, s in self.layout())

    def prior_vectors(self):
        """(mean, sd) flat vectors in the layout order."""
        mean, sd = {}, {}
        for name, shape in self.layout():
            if name.startswith("offset_"):
                mean[name] = np.zeros(shape)
                sd[name] = np.full(shape, self.priors.pointing_scale_arcmin)
            else:
                mean[name] = np.broadcast_to(self.prior.mean[name], shape or ())
                sd[name] = np.broadcast_to(self.prior.sd[name], shape or ())
        return np.asarray(self.pack(mean)), np.asarray(self.pack(sd))

    def model_signal(self, vec, arrays=None):
        """List of model signals (mK), one per transit, for a flat parameter vector."""
        p = self.unpack(vec)
        nat = {k: p[k] for k in self.beam_names}
        out = []
        for i, arr in enumerate(self.arrays if arrays is None else arrays):
            off = p[f"offset_{i}"] * RAD_PER_ARCMIN if self.pointing else None
            out.append(
                transit_model(
                    nat,
                    arr,
                    self.x_star_nominal,
                    self.y_star_nominal,
                    p["log_r_k"][i],
                    off,
                    self.smear_nodes,
                )
            )
        return out

    def data_residuals(self, vec, arrays=None):
        """Normalised residuals, all transits concatenated: (obs - model)/sigma (white) or
        whitened by the correlated noise model (:meth:`whitened_residuals`); their sum of
        squares is the chi2."""
        arrays = self.arrays if arrays is None else arrays
        mods = self.model_signal(vec, arrays)
        if self.noise == "white":
            return jnp.concatenate(
                [(a["obs"] - m) / a["sigma"] for a, m in zip(arrays, mods, strict=True)]
            )
        return jnp.concatenate(
            [
                self.whitened_residuals(i, a, a["obs"] - m)
                for i, (a, m) in enumerate(zip(arrays, mods, strict=True))
            ]
        )

    def initial_vector(self):
        """Start of the MAP fit: prior means, r_k from the data's peak, g1 = 0.05."""
        mean, _ = self.prior_vectors()
        init = self.unpack(jnp.asarray(mean))
        init["log_r_k"] = jnp.log(
            jnp.asarray([max(float(np.max(t.obs_mk)), 1e-6) for t in self.transits])
        )
        if "g1" in init:
            init["g1"] = 0.05
        return np.asarray(self.pack(init))

    @property
    def n_data(self) -> int:
        """Number of data samples, all transits together."""
        return sum(t.n for t in self.transits)
