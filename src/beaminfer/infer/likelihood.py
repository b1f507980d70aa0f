"""The noise likelihood of a beam model: white, or correlated with fixed 1/f parameters.

The third of the three parts a :class:`~beaminfer.infer.models.BeamModel` composes (the
beam family, :mod:`beaminfer.beams.family`; the pointing/smearing transform,
:mod:`beaminfer.infer.pointing`; this likelihood). ``white``: each sample
N(model, sigma^2), independent. ``correlated``: white plus the TOD's 1/f noise, its
parameters fixed (docs/noise.md): in ring mode each ring's samples are one Gaussian
block whose inverse Cholesky factor is precomputed
(:func:`beaminfer.infer.noise_cov.ring_whiteners`), optionally with a per-ring baseline
offset marginalised (``offset_sd_mk`` > 0); at the full rate (every circle, imported)
the whole series is one Gaussian with the O(N) celerite factorisation of
:mod:`beaminfer.infer.quasisep` (chi2, the exact MAP), and the MAP fit and the sampler
take each planet crossing conditioned on its off-beam context
(:mod:`beaminfer.infer.noise_crossings`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import numpyro
import numpyro.distributions as dist

from beaminfer.errors import BeamInferError
from beaminfer.infer import noise_cov, noise_crossings


@dataclass(frozen=True)
class NoiseLikelihood:
    """The resolved noise model of a set of transits and its precomputed factors.

    Build it with :meth:`resolve`.

    Parameters
    ----------
    kind : {"white", "correlated"}
        The noise model.
    specs : tuple of NoiseSpec
        Each transit's fixed noise parameters.
    offset_sd_mk : float
        Correlated ring mode: prior sd (mK) of a per-ring baseline offset (0: none).
    factors : tuple of dict or None
        Correlated: each transit's numpy factors of its full arrays; None: white.
    valid : tuple
        Correlated ring mode: each transit's indices of the real (unpadded) block
        entries, None for a series; empty for white noise.
    """

    kind: str
    specs: tuple
    offset_sd_mk: float = 0.0
    factors: tuple | None = None
    valid: tuple = ()

    @classmethod
    def resolve(cls, noise: str, specs, offset_sd_mk: float, factors, transits):
        """The likelihood of ``transits`` under ``noise`` (``"auto"`` resolved).

        Parameters
        ----------
        noise : {"white", "correlated", "auto"}
            The noise model asked for; ``"auto"``: correlated where a transit's f_knee > 0.
        specs : sequence of NoiseSpec or None
            The fixed noise parameters; None: from the TODs' attributes
            (:func:`~beaminfer.infer.noise_cov.noise_spec`).
        offset_sd_mk : float
            See the class.
        factors : tuple of dict or None
            Factors computed before (a model's copy keeps them); None: computed here
            where the noise is correlated.
        transits : list of TransitData
            The transits.

        Returns
        -------
        NoiseLikelihood
            The resolved likelihood.

        Raises
        ------
        BeamInferError
            A wrong number of specifications, a negative offset sd, or a transit
            without the sample times or the sample rate correlated noise needs.
        """
        if specs is None:
            specs = tuple(noise_cov.noise_spec(t.attrs, t.time_s) for t in transits)
        if len(specs) != len(transits):
            raise BeamInferError("one noise specification per transit is needed")
        specs = tuple(specs)
        kind = noise_cov.choose_noise(noise, specs)
        if not offset_sd_mk >= 0:
            raise BeamInferError("the noise offset sd must be >= 0")
        if kind != "correlated":
            return cls(kind, specs, offset_sd_mk)
        partial = cls(kind, specs, offset_sd_mk)
        if factors is None:
            for t in transits:
                if t.time_s is None:
                    raise BeamInferError(f"{t.path}: no sample times for correlated noise")
            factors = tuple(
                partial.transit_factors(t, spec) for t, spec in zip(transits, specs, strict=True)
            )
        valid = []
        for extra in factors:
            mask = extra.get("w_mask")
            valid.append(None if mask is None else np.flatnonzero(mask.ravel() > 0))
        return cls(kind, specs, offset_sd_mk, tuple(factors), tuple(valid))

    def transit_factors(self, t, spec, keep=None) -> dict:
        """The numpy factors of one transit's correlated likelihood (``keep``: pruned).

        Parameters
        ----------
        t : TransitData
            The transit.
        spec : NoiseSpec
            Its noise parameters.
        keep : numpy.ndarray, optional
            The samples the likelihood keeps (the others are conditioned on); at the full
            rate the sampler's crossings, each conditioned on its off-beam context.

        Returns
        -------
        dict
            ``q_*`` series factors (full rate, all samples), the crossings' whiteners
            (full rate, ``keep``) or ``w_*`` ring blocks.

        Raises
        ------
        BeamInferError
            No sample rate, or per-ring offsets asked of every-circle data.
        noise_crossings.CrossingsTooLong
            Full rate with ``keep``: the crossings are too long for blocks (the caller
            keeps the whole series).
        """
        if not math.isfinite(spec.sample_rate_hz):
            raise BeamInferError(
                f"{t.path}: no 'sample_rate_hz' attribute, which the correlated noise needs"
            )
        if spec.sampling != "ring":  # full rate: every circle, imported, continuous
            if self.offset_sd_mk > 0:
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
            offset_sd_mk=self.offset_sd_mk,
        )

    def record(self, likelihood_arrays=None) -> dict:
        """The noise model and its fixed parameters, JSON-able (every output records it;
        ``likelihood_arrays``: as :meth:`name`)."""
        return {
            "model": self.kind,
            "likelihood": self.name(likelihood_arrays),
            "offset_sd_mk": self.offset_sd_mk,
            "transits": [s.record() for s in self.specs],
        }

    def name(self, likelihood_arrays=None) -> str:
        """The likelihood used, in words (products and reports record it).

        Parameters
        ----------
        likelihood_arrays : sequence of dict, optional
            The sampler's arrays (a whitened model's): at the full rate they say, per
            transit, whether its crossings were cut into blocks (``w_inv``) or it kept
            the exact series (crossings too close together, e.g. a TOD of in-patch arcs
            only). None: a model not yet whitened, which blocks where it can.
        """
        if self.kind == "white":
            return "white: independent Gaussian samples"
        if self.specs[0].sampling == "ring":
            return "correlated: per-ring Gaussian blocks"
        return f"correlated: {self._full_rate_mode(likelihood_arrays)}"

    @staticmethod
    def _full_rate_mode(likelihood_arrays) -> str:
        """The full-rate likelihood in words: the crossings' blocks, the series, or both."""
        series = "the exact O(N) series (celerite)"
        if likelihood_arrays is None:
            return (
                f"{noise_crossings.NAME} where the crossings are apart, else {series} "
                "(MAP, sampler); chi2 on the exact O(N) series"
            )
        blocked = sum("w_inv" in a for a in likelihood_arrays)
        if blocked == len(likelihood_arrays):
            return f"{noise_crossings.NAME} (MAP, sampler), chi2 on the exact O(N) series"
        if blocked == 0:
            return f"{series} (MAP, sampler): the crossings are too close for blocks"
        return (
            f"{noise_crossings.NAME} for {blocked} of {len(likelihood_arrays)} transits, "
            f"{series} for the others (crossings too close for blocks)"
        )

    def line(self, likelihood_arrays=None) -> str:
        """One line naming the noise model, for tables and reports (``likelihood_arrays``:
        as :meth:`name`)."""
        if self.kind == "white":
            return "noise: white (independent samples, sigma from the TOD)"
        s = self.specs[0]
        mode = (
            "per-ring blocks"
            if s.sampling == "ring"
            else f"full rate: {self._full_rate_mode(likelihood_arrays)}"
        )
        off = f", per-ring offset sd {self.offset_sd_mk:g} mK" if self.offset_sd_mk else ""
        return (
            f"noise: correlated ({mode}; sigma {s.sigma_mk:.4g} mK, f_knee {s.f_knee_hz:.4g} Hz, "
            f"slope {s.slope:.3g}, from {s.source}{off})"
        )

    def key(self, likelihood_arrays) -> tuple:
        """What the traced likelihood depends on beyond the white model's structure."""
        if self.kind == "white":
            return ()
        shapes = tuple(
            tuple(sorted((k, tuple(np.shape(v))) for k, v in a.items() if k[:2] in ("w_", "q_")))
            for a in likelihood_arrays
        )
        return ("correlated", shapes)

    def loglike_terms(self, arr, resid):
        """(terms, groups): per-ring (ring mode) or per-sample (series) log-likelihoods.

        In ring mode ``groups`` is None (one term per ring); in every-circle mode the
        terms are the celerite's per-sample conditionals in time order and ``groups``
        their ring index (sum per ring: ln p(ring | earlier samples)).
        """
        if "w_inv" in arr:
            return noise_cov.block_loglike(arr, resid), None
        return noise_cov.series_loglike_terms(arr, resid), arr["ring"][arr["q_order"]]

    def loglike(self, arr, resid):
        """The correlated log-likelihood (scalar) of one transit's residuals."""
        return jnp.sum(self.loglike_terms(arr, resid)[0])

    def observe(self, i: int, arr, mu) -> None:
        """The NumPyro site ``obs_<i>`` of transit ``i``'s data given its model ``mu``."""
        if self.kind == "white":
            numpyro.sample(f"obs_{i}", dist.Normal(mu, arr["sigma"]).to_event(1), obs=arr["obs"])
        else:
            numpyro.factor(f"obs_{i}", self.loglike(arr, arr["obs"] - mu))

    def whitened(self, i: int, arr, resid):
        """Transit ``i``'s residuals whitened: resid / sigma, L^-1 resid per ring, or the
        celerite innovations (length: its samples)."""
        if self.kind == "white":
            return resid / arr["sigma"]
        if "w_inv" in arr:
            return noise_cov.block_whiten(arr, resid).reshape(-1)[self.valid[i]]
        return noise_cov.series_whiten(arr, resid)

    def padded_residuals(self, arrays, models):
        """All transits' whitened residuals with the ring blocks' pads kept (as zeros).

        The same sum of squares as :meth:`residuals` (a pad, of a ring block or of the
        sample axis, whitens to exactly 0), but its length is that of the arrays' shapes
        alone, so that it traces for arrays padded to a bucket
        (:func:`beaminfer.infer.batched.pad_likelihood`): white noise, or ring blocks.
        """
        if self.kind == "white":
            return self.residuals(arrays, models)
        out = []
        for a, m in zip(arrays, models, strict=True):
            if "w_inv" not in a:
                raise BeamInferError("padded residuals need white noise or ring blocks")
            out.append(noise_cov.block_whiten(a, a["obs"] - m).reshape(-1))
        return jnp.concatenate(out)

    def residuals(self, arrays, models):
        """All transits' whitened residuals, concatenated (their sum of squares: chi2)."""
        if self.kind == "white":
            return jnp.concatenate(
                [(a["obs"] - m) / a["sigma"] for a, m in zip(arrays, models, strict=True)]
            )
        return jnp.concatenate(
            [
                self.whitened(i, a, a["obs"] - m)
                for i, (a, m) in enumerate(zip(arrays, models, strict=True))
            ]
        )
