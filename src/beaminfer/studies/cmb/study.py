"""The paper's Sect. 3.3 study: one CMB sky through several beams along scan circles.

The default beams are the paper's Table 2 fits to the 30 GHz GRASP8 beam
(alpha = 80 deg): a circular Gaussian (sigma 14.9583') and an elliptical
Gaussian (sigma 15.0102', r 1.3602, eps 20.97 deg), each at its fitted centre.
The "realistic" beam here is a STAND-IN (:func:`standin_realistic_beam`), not
the GRASP8 beam: pass a tabulated physical-optics beam as an
:class:`OffAxisBeam` to study a real one.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from beaminfer.beams.harmonics import OffsetResponse, blm_from_offsets, elliptical_gaussian
from beaminfer.constants import RAD_PER_ARCMIN
from beaminfer.errors import BeamInferError
from beaminfer.studies.cmb.convolve import beam_pointing, convolve_tod
from beaminfer.studies.cmb.scan import ScanSamples
from beaminfer.studies.cmb.sky import realise_sky_alm

#: Paper Table 2 (GRASP8 Alcatel case1 beam, Jupiter I, alpha = 80 deg), x0, y0 are x*_T, y*_T.
TABLE2_CIRCULAR = {"sigma_arcmin": 14.9583, "x0": -5.5751e-2, "y0": 7.2991e-2}
TABLE2_ELLIPTICAL = {
    "sigma_arcmin": 15.0102,
    "r": 1.3602,
    "eps_deg": 20.97,
    "x0": -5.5756e-2,
    "y0": 7.3001e-2,
}
#: Coma-like lobe of the stand-in realistic beam: peak relative to the main beam, offset from
#: the centre radially away from the optical axis and width, both in units of sigma.
STANDIN_LOBE = {"amplitude": 0.02, "offset_sigma": 2.5, "width_sigma": 1.0}
#: Order in which pairs are differenced when present (paper Figs. 8, 9, 10).
PAPER_PAIRS = (("elliptical", "circular"), ("circular", "realistic"), ("elliptical", "realistic"))


@dataclass(frozen=True)
class OffAxisBeam:
    """A beam response in direction-cosine offsets, centred at telescope (x0, y0).

    ``theta_max_rad`` bounds its support around the centre; ``description``
    goes into the outputs.
    """

    name: str
    response: OffsetResponse
    x0: float
    y0: float
    theta_max_rad: float
    description: str
    params: dict = field(default_factory=dict)


def gaussian_beam(
    name: str,
    sigma_arcmin: float,
    *,
    r: float = 1.0,
    eps_deg: float = 0.0,
    x0: float,
    y0: float,
    n_sigma: float = 8.0,
) -> OffAxisBeam:
    """The paper's Eq. 1 beam (circular for r = 1) as an :class:`OffAxisBeam`."""
    kind = "circular" if r == 1.0 else "elliptical"
    return OffAxisBeam(
        name=name,
        response=elliptical_gaussian(sigma_arcmin, r, eps_deg),
        x0=float(x0),
        y0=float(y0),
        theta_max_rad=n_sigma * sigma_arcmin * np.sqrt(r) * RAD_PER_ARCMIN,
        description=f"{kind} Gaussian sigma={sigma_arcmin}' r={r} eps={eps_deg} deg",
        params={"sigma_arcmin": sigma_arcmin, "r": r, "eps_deg": eps_deg, "x0": x0, "y0": y0},
    )


def standin_realistic_beam(
    sigma_arcmin: float = TABLE2_ELLIPTICAL["sigma_arcmin"],
    r: float = TABLE2_ELLIPTICAL["r"],
    eps_deg: float = TABLE2_ELLIPTICAL["eps_deg"],
    x0: float = TABLE2_ELLIPTICAL["x0"],
    y0: float = TABLE2_ELLIPTICAL["y0"],
    amplitude: float = STANDIN_LOBE["amplitude"],
    offset_sigma: float = STANDIN_LOBE["offset_sigma"],
    width_sigma: float = STANDIN_LOBE["width_sigma"],
) -> OffAxisBeam:
    """STAND-IN for the GRASP8 beam: elliptical Gaussian plus a coma-like side lobe.

    J = J_ell(u) + A exp(-|u - d|^2 / (2 w^2)), with J_ell paper Eq. 1 (default:
    the Table 2 elliptical fit), A = ``amplitude`` (0.02, i.e. -17 dB), d of
    length ``offset_sigma`` sigma along the unit vector from the optical axis
    to the beam centre (coma points radially), w = ``width_sigma`` sigma. It
    only makes the beam asymmetric beyond an ellipse in a plausible way; it
    is not a physical-optics beam and gives no claim on the paper's numbers.
    """
    core = elliptical_gaussian(sigma_arcmin, r, eps_deg)
    sigma = sigma_arcmin * RAD_PER_ARCMIN
    radial = np.array([x0, y0]) / np.hypot(x0, y0)
    dx0, dy0 = offset_sigma * sigma * radial
    w2 = (width_sigma * sigma) ** 2

    def response(dx, dy):
        return core(dx, dy) + amplitude * np.exp(-0.5 * ((dx - dx0) ** 2 + (dy - dy0) ** 2) / w2)

    reach = max(8.0 * sigma * np.sqrt(r), (offset_sigma + 8.0 * width_sigma) * sigma)
    return OffAxisBeam(
        name="realistic",
        response=response,
        x0=float(x0),
        y0=float(y0),
        theta_max_rad=reach,
        description=(
            "STAND-IN realistic beam (not GRASP8): elliptical Gaussian "
            f"sigma={sigma_arcmin}' r={r} eps={eps_deg} deg plus a coma-like lobe of "
            f"{amplitude} peak at {offset_sigma} sigma radially outward, width {width_sigma} sigma"
        ),
        params={
            "sigma_arcmin": sigma_arcmin,
            "r": r,
            "eps_deg": eps_deg,
            "x0": x0,
            "y0": y0,
            "lobe_amplitude": amplitude,
            "lobe_offset_sigma": offset_sigma,
            "lobe_width_sigma": width_sigma,
        },
    )


def default_beams() -> dict[str, OffAxisBeam]:
    """Table 2 circular and elliptical fits, and the stand-in realistic beam."""
    return {
        "realistic": standin_realistic_beam(),
        "elliptical": gaussian_beam("elliptical", **TABLE2_ELLIPTICAL),
        "circular": gaussian_beam("circular", **TABLE2_CIRCULAR),
    }


def difference_pairs(names) -> list[tuple[str, str]]:
    """The paper's pairs (Figs. 8-10) among ``names``, then any other pair in given order."""
    names = list(names)
    pairs = [p for p in PAPER_PAIRS if p[0] in names and p[1] in names]
    seen = {frozenset(p) for p in pairs}
    for a, b in itertools.combinations(names, 2):
        if frozenset((a, b)) not in seen:
            pairs.append((a, b))
    return pairs


def expected_difference_rms_uk(
    cl: np.ndarray, beam_a: OffAxisBeam, beam_b: OffAxisBeam, *, lmax: int, mmax: int
) -> float:
    """Ensemble rms of TOD(a) - TOD(b) over isotropic skies with spectrum ``cl``.

    Both beams are expanded in the beam frame of ``a`` (``b`` shifted by the
    offset of its centre), and since rotations are unitary within each l,
    <(T_a - T_b)^2> = sum_l C_l sum_{m=-l..l} |b^a_lm - b^b_lm|^2 for every
    pointing. The rms of one realisation along a few circles scatters about it.
    """
    dx, dy = beam_b.x0 - beam_a.x0, beam_b.y0 - beam_a.y0

    def shifted(u, v):
        return beam_b.response(u - dx, v - dy)

    reach = max(beam_a.theta_max_rad, beam_b.theta_max_rad + np.hypot(dx, dy))
    ba = blm_from_offsets(
        beam_a.response, lmax, mmax, x0=beam_a.x0, y0=beam_a.y0, theta_max_rad=reach
    )
    bb = blm_from_offsets(shifted, lmax, mmax, x0=beam_a.x0, y0=beam_a.y0, theta_max_rad=reach)
    cl = np.asarray(cl, dtype=np.float64)
    if cl.size < lmax + 1:
        raise BeamInferError(f"the spectrum reaches l = {cl.size - 1} < lmax = {lmax}")
    d2 = np.abs(ba - bb) ** 2
    weight = np.concatenate(
        [np.full(lmax + 1 - m, 1.0 if m == 0 else 2.0) for m in range(mmax + 1)]
    )
    ell = np.concatenate([np.arange(m, lmax + 1) for m in range(mmax + 1)])
    return float(np.sqrt(np.sum(cl[ell] * weight * d2)))


@dataclass
class StudyResult:
    """TODs (uK) per beam, differences per pair, rms table and timings (s)."""

    tods: dict[str, np.ndarray]
    differences: dict[tuple[str, str], np.ndarray]
    rms_uk: dict[str, float]
    sky_rms_uk: float
    timings_s: dict[str, float]
    lmax: int
    mmax: int
    seed: int


def run_study(
    cl: np.ndarray,
    samples: ScanSamples,
    beams: dict[str, OffAxisBeam],
    *,
    lmax: int = 1200,
    mmax: int = 8,
    seed: int = 1234,
    nthreads: int = 2,
    epsilon: float = 1e-7,
) -> StudyResult:
    """Convolve one sky realisation with each beam along ``samples``; difference the TODs.

    Parameters
    ----------
    cl : numpy.ndarray
        Sky spectrum C_l in uK^2 (l from 0).
    samples : ScanSamples
        Telescope frames of the samples.
    beams : dict
        Name -> :class:`OffAxisBeam`, each at its own centre (x0, y0).
    lmax, mmax : int
        Band limit and beam azimuthal order. The defaults resolve the 30 GHz
        beams (docs/cmb_convolution.md has the convergence check).
    seed : int
        Sky realisation seed.
    nthreads : int
        Threads for ducc0.
    epsilon : float
        Interpolation accuracy for ducc0.totalconvolve.
    """
    if not beams:
        raise BeamInferError("no beams to convolve")
    timings = {}
    t0 = time.perf_counter()
    sky = realise_sky_alm(cl, lmax, seed)
    timings["sky_alm"] = time.perf_counter() - t0
    tods = {}
    for name, beam in beams.items():
        t0 = time.perf_counter()
        blm = blm_from_offsets(
            beam.response,
            lmax,
            mmax,
            x0=beam.x0,
            y0=beam.y0,
            theta_max_rad=beam.theta_max_rad,
            nthreads=nthreads,
        )
        t1 = time.perf_counter()
        theta, phi, psi = beam_pointing(samples.x_t, samples.y_t, samples.z_t, beam.x0, beam.y0)
        tods[name] = convolve_tod(
            sky, blm, lmax, mmax, theta, phi, psi, nthreads=nthreads, epsilon=epsilon
        )
        t2 = time.perf_counter()
        timings[f"beam_alm_{name}"] = t1 - t0
        timings[f"convolve_{name}"] = t2 - t1
    diffs = {(a, b): tods[a] - tods[b] for a, b in difference_pairs(beams)}
    rms = {f"{a}-{b}": float(np.sqrt(np.mean(d * d))) for (a, b), d in diffs.items()}
    first = next(iter(tods.values()))
    timings["total"] = sum(timings.values())
    return StudyResult(
        tods=tods,
        differences=diffs,
        rms_uk=rms,
        sky_rms_uk=float(np.sqrt(np.mean(first * first))),
        timings_s=timings,
        lmax=int(lmax),
        mmax=int(mmax),
        seed=int(seed),
    )
