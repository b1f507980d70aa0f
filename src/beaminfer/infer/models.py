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

:class:`BeamModel` is small: it composes three parts, the way tinygp composes a kernel,
a noise model and a solver: the beam family (:class:`~beaminfer.beams.family.BeamFamily`:
the kind's parameters and priors), the pointing/smearing transform
(:class:`~beaminfer.infer.pointing.PointingTransform`) and the noise likelihood
(:class:`~beaminfer.infer.likelihood.NoiseLikelihood`), and binds them to the transits'
arrays, the amplitudes' priors and the flat parameter vector.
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

from beaminfer.beams.family import BeamFamily
from beaminfer.config.scenario import Priors
from beaminfer.constants import PLANETS, RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.formats.tod import TransitData
from beaminfer.infer import noise_crossings
from beaminfer.infer.likelihood import NoiseLikelihood
from beaminfer.infer.params import BEAM_NAMES, GAUSSIAN_NAMES, reported
from beaminfer.infer.physics import transit_model
from beaminfer.infer.pointing import PointingTransform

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
    #: the three parts: beam family, pointing/smearing transform, noise likelihood
    family: BeamFamily = field(init=False, repr=False)
    transform: PointingTransform = field(init=False, repr=False)
    likelihood: NoiseLikelihood = field(init=False, repr=False)

    def __post_init__(self):
        if self.kind not in MODELS:
            raise BeamInferError(f"unknown model {self.kind!r}: choose one of {MODELS}")
        if not self.transits:
            raise BeamInferError("no TOD file given")
        transform = PointingTransform(
            self.pointing, self.smearing, self.smear_nodes_n, self.priors.pointing_scale_arcmin
        )
        for t in self.transits:
            if t.n == 0:
                raise BeamInferError(
                    f"{t.path}: every sample is flagged (flags != 0): no data left to fit"
                )
            transform.require([t])
        first = self.transits[0]
        derived = {
            "family": BeamFamily(self.kind),
            "transform": transform,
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
        """Resolve the noise likelihood and, if correlated, add its factors to the arrays."""
        lik = NoiseLikelihood.resolve(
            self.noise, self.noise_specs, self.noise_offset_sd_mk, self.noise_factors, self.transits
        )
        object.__setattr__(self, "likelihood", lik)
        object.__setattr__(self, "noise_specs", lik.specs)
        object.__setattr__(self, "noise", lik.kind)
        if lik.factors is not None:
            object.__setattr__(self, "noise_factors", lik.factors)
            for extra, arr in zip(lik.factors, self.arrays, strict=True):
                arr.update({k: jnp.asarray(v) for k, v in extra.items()})

    def _noise_factors(self, t: TransitData, spec, keep=None) -> dict:
        """The numpy factors of one transit's correlated likelihood (``keep``: pruned)."""
        return self.likelihood.transit_factors(t, spec, keep)

    def _sampler_arrays(self):
        """The sampler's likelihood arrays once whitened (None before: not yet chosen)."""
        return self.likelihood_arrays if self.whitening is not None else None

    def noise_record(self) -> dict:
        """The noise model and its fixed parameters, JSON-able (every output records it)."""
        return self.likelihood.record(self._sampler_arrays())

    def noise_likelihood_name(self) -> str:
        """The likelihood used, in words (products and reports record it)."""
        return self.likelihood.name(self._sampler_arrays())

    def noise_line(self) -> str:
        """One line naming the noise model, for tables and reports."""
        return self.likelihood.line(self._sampler_arrays())

    def noise_key(self) -> tuple:
        """What the traced likelihood depends on beyond the white model's structure."""
        return self.likelihood.key(self.likelihood_arrays)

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
        return self.likelihood.loglike(arr, resid)

    def noise_loglike_terms(self, arr, resid):
        """(terms, groups): per-ring (ring mode) or per-sample (series) log-likelihoods
        (:meth:`~beaminfer.infer.likelihood.NoiseLikelihood.loglike_terms`)."""
        return self.likelihood.loglike_terms(arr, resid)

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
        return self.likelihood.whitened(i, arr, resid)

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
            factors = {}
            if self.noise == "correlated":  # the pruned samples are conditioned on
                try:
                    factors = self._noise_factors(t, spec, keep=keep)
                except noise_crossings.CrossingsTooLong:  # in-patch arcs: the whole series
                    likelihood_arrays.append(arr)
                    continue
            if "w_prec" in factors:
                # the full-rate crossings: the samples laid out crossing by crossing, as
                # the padded blocks (no gather in the traced likelihood); a pad repeats a
                # kept sample with dist_corr = 0 and obs = 0, whose model is 0
                index = factors.pop("w_index").ravel()
                pad = factors["w_mask"].ravel() == 0
                idx = np.where(pad, keep[0], keep[index])
            else:
                # pad to a multiple of PAD_TO samples so that transits of similar size
                # share one compiled sampler (the pads as above: a constant term)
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
                **factors,
            }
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
        return self.family.names

    @property
    def order(self) -> int:
        """The Gauss-Hermite order n of a ``hermite<n>`` model; 0 for a Gaussian one."""
        return self.family.order

    @property
    def smear_nodes(self):
        """Fractions of a sample averaged over with smearing (None without)."""
        return self.transform.smear_nodes

    def _prior_spec(self) -> PriorSpec:
        p = self.priors
        mean, sd = self.family.prior(p, self.x_star_nominal, self.y_star_nominal)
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
            if whitening is not None:
                offsets = self.transform.offsets(p, i)
            else:
                offsets = self.transform.sample_offsets(i, t.n_rings)
            mu = transit_model(
                nat,
                arr,
                self.x_star_nominal,
                self.y_star_nominal,
                log_r_k[i],
                offsets,
                self.smear_nodes,
            )
            self.likelihood.observe(i, arr, mu)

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
        return out + self.transform.layout(self.transits)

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
                mean[name], sd[name] = self.transform.prior(shape)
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
            off = self.transform.offsets(p, i)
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
        return self.likelihood.residuals(arrays, self.model_signal(vec, arrays))

    def padded_data_residuals(self, vec, arrays):
        """:meth:`data_residuals` of arrays padded to a bucket (their pads as zeros: the
        same chi2; :meth:`~beaminfer.infer.likelihood.NoiseLikelihood.padded_residuals`)."""
        return self.likelihood.padded_residuals(arrays, self.model_signal(vec, arrays))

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
