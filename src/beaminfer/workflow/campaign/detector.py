"""One detector's scenario: the campaign scenario with the detector's beam, noise and band.

The campaign scenario fixes the mission, the scanning law, the targets and the priors'
widths; each detector of the focal plane brings its beam (width, ellipticity,
orientation, centre), its noise, its sample rate and its frequency. From those:

- the along-scan sample step follows the sample rate: step = 360' rpm sin(alpha) / rate
  (``scanning.sample_step_arcmin``, the step along the boresight circle);
- the patch half-width scales with the beam: ``patch_sigmas`` major-axis sigmas (never
  below the scenario check's 3.4);
- the prior on sigma is centred on the detector's nominal width, the centroid prior on
  its nominal (focal-plane) centre: ``priors.centroid_x_star``/``y_star``. The campaign
  measures the centre offsets from the boresight (its TODs' nominal centre is (0, 0),
  :data:`beaminfer.workflow.campaign.compute.NOMINAL_CENTRE`), so that every detector's
  model has the same compiled structure and detectors can be sampled in one batch;
- the planets' T_b are the published ones at the detector's frequency
  (:func:`channel_tb_k`);
- with the precessing scanning law (LiteBIRD, :mod:`beaminfer.simulate.passes`) the TODs
  are in the detector's own frame: ``beam.detector_quat`` is the detector's ``quat`` (or
  the smallest rotation taking the boresight to its centre), the beam centre and the
  centroid prior are (0, 0) in that frame (the fit measures the pointing offset) and
  ``psi_ell_deg`` is measured from the detector's x axis;
- the noise is the detector's NET (or white level) and, unless the campaign fits white
  noise only, its 1/f noise (``f_knee_hz``, ``slope``: the simulator's ring-averaged 1/f
  noise, :mod:`beaminfer.instrument.noise`).
"""

from __future__ import annotations

import math

from beaminfer.config.focalplane import Detector
from beaminfer.config.scenario import PATCH_BEAM_SIGMAS, Scenario, with_overrides
from beaminfer.constants import PUBLISHED_TB, published_tb

#: Default patch half-width, in major-axis beam sigmas (the paper's 4.15 deg is 15.6).
PATCH_SIGMAS = 8.0


def nominal_band_ghz(planet: str, frequency_ghz: float, source: str = "planck_lfi"):
    """The nominal band of ``PUBLISHED_TB`` (``source``) within 10 % of a frequency, or None.

    A focal plane gives centre frequencies (LFI: 28.4, 44.1, 70.4 GHz); the published
    values are keyed by nominal band (30, 44, 70 GHz).
    """
    bands = [f for (p, f), r in PUBLISHED_TB.items() if p == planet and r.source_key == source]
    near = [f for f in bands if abs(f / frequency_ghz - 1.0) <= 0.1]
    return min(near, key=lambda f: abs(f - frequency_ghz)) if near else None


def channel_tb_k(sc: Scenario, planet: str, frequency_ghz: float) -> tuple[float, str]:
    """The T_b simulated for ``planet`` in a band, and where it comes from.

    An explicit ``targets.t_b_k`` entry of the scenario wins; otherwise the published
    Planck-LFI value of the nominal band (:func:`nominal_band_ghz`,
    :func:`beaminfer.constants.published_tb`); otherwise the scenario's default (the
    paper's 30 GHz value), said so in the source string.

    Parameters
    ----------
    sc : Scenario
        The campaign scenario.
    planet : str
        The planet.
    frequency_ghz : float
        The detector's centre frequency.

    Returns
    -------
    tuple
        ``(t_b_k, source)``.
    """
    if planet in sc.targets.t_b_k:
        return float(sc.targets.t_b_k[planet]), "scenario targets.t_b_k"
    band = nominal_band_ghz(planet, frequency_ghz)
    if band is not None:
        rec = published_tb(planet, band)
        return float(rec.t_b_k), f"published_tb({planet}, {band:g} GHz): {rec.source}"
    return sc.targets.brightness_k(
        planet
    ), f"the scenario's default (no published {planet} T_b near {frequency_ghz:g} GHz)"


def sample_step_arcmin(sc: Scenario, sample_rate_hz: float) -> float:
    """The along-scan step (arcmin, on the boresight circle) of a sample rate."""
    s = sc.scanning
    return 360.0 * s.spin_rate_rpm * math.sin(math.radians(s.alpha_deg)) / sample_rate_hz


def detector_overrides(
    sc: Scenario, det: Detector, *, patch_sigmas: float = PATCH_SIGMAS, one_over_f: bool = True
) -> dict:
    """The scenario sections one detector replaces (see the module docstring).

    Parameters
    ----------
    sc : Scenario
        The campaign scenario.
    det : Detector
        The detector.
    patch_sigmas : float
        Patch half-width in major-axis sigmas.
    one_over_f : bool
        Simulate the detector's 1/f noise (``f_knee_hz``, ``slope``); False: white only.

    Returns
    -------
    dict
        ``{section: {key: value}}``, as :func:`~beaminfer.config.scenario.with_overrides`
        takes them.
    """
    sigma = det.beam_sigma_arcmin
    x, y = det.centre
    sigma_major = sigma * math.sqrt(det.ellipticity)
    patch = max(patch_sigmas, PATCH_BEAM_SIGMAS + 0.1) * sigma_major / 60.0
    noise = {"net_uk_sqrt_s": det.net_uk_sqrt_s, "radiometers": 1, "slope": det.slope}
    if det.net_uk_sqrt_s <= 0:
        noise["white_sigma_mk"] = det.white_sigma_mk
    noise["f_knee_hz"] = det.f_knee_hz if one_over_f else 0.0
    tb = {p: channel_tb_k(sc, p, det.frequency_ghz)[0] for p in sc.targets.planets}
    beam = {
        "kind": "gaussian",
        "sigma_arcmin": sigma,
        "r": det.ellipticity,
        "eps_deg": det.psi_ell_deg,
        "x_star": x,
        "y_star": y,
    }
    if sc.scanning.spin_axis_law == "precessing":
        beam.update(detector_quat=detector_quaternion(det), x_star=0.0, y_star=0.0)
        x = y = 0.0
    return {
        "beam": beam,
        "scanning": {
            "sample_step_arcmin": sample_step_arcmin(sc, det.sample_rate_hz),
            "patch_half_width_deg": patch,
        },
        "noise": noise,
        "targets": {"t_b_k": tb},
        "priors": {"sigma_median_arcmin": sigma, "centroid_x_star": x, "centroid_y_star": y},
    }


def detector_quaternion(det: Detector) -> tuple:
    """The detector-to-boresight quaternion (x, y, z, w) of a detector.

    Its ``quat`` if given; otherwise the smallest rotation taking the boresight e_z to the
    line of sight (x*, y*, sqrt(1 - x*^2 - y*^2)): about the axis e_z x z_D.
    """
    if det.quat:
        return tuple(float(v) for v in det.quat)
    x, y = det.centre
    rho = math.hypot(x, y)
    if rho == 0.0:
        return (0.0, 0.0, 0.0, 1.0)
    half = 0.5 * math.asin(rho)
    s = math.sin(half) / rho  # axis (-y, x, 0) / rho
    return (-y * s, x * s, 0.0, math.cos(half))


def detector_scenario(
    sc: Scenario, det: Detector, *, patch_sigmas: float = PATCH_SIGMAS, one_over_f: bool = True
):
    """The scenario of one detector (see the module docstring).

    Parameters
    ----------
    sc : Scenario
        The campaign scenario.
    det : Detector
        The detector.
    patch_sigmas : float
        Patch half-width in major-axis sigmas.
    one_over_f : bool
        Simulate the detector's 1/f noise; False: white noise only.

    Returns
    -------
    Scenario
        Validated.
    """
    return with_overrides(
        sc, **detector_overrides(sc, det, patch_sigmas=patch_sigmas, one_over_f=one_over_f)
    )
