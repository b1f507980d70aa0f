"""Physical constants and planet data, with their sources.

Radii are the IAU 1-bar equatorial and polar radii (Archinal et al. 2018,
"Report of the IAU Working Group on Cartographic Coordinates and Rotational
Elements: 2015", Celest. Mech. Dyn. Astr. 130, 22). The quoted uncertainties
are those of the same report (Jupiter +-4 km eq., +-10 km pol.; Saturn +-4 km
eq., +-10 km pol.).
Brightness temperatures: the paper's assumed 30 GHz values (Burigana et al.
2000, Sect. 2.3) and the Planck-LFI measurements at 30 GHz (Jupiter 144.9 +- 0.2 K;
Saturn disc 140.0 +- 1.4 K). These two figures are those of Maris et al. 2021, A&A 647,
A104 ("Revised planet brightness temperatures using the Planck/LFI 2018 data release",
abstract), which extends the 2013 and 2015 LFI calibration papers; the field is still
named ``t_b_planck_k`` (its older attribution to Planck 2015 results. IV could not be
confirmed from a stored source). ``PUBLISHED_TB`` below holds every channel.
North-pole orientations: the IAU 2015 recommended models of the same report (Archinal
et al. 2018, Table 2): right ascension alpha_0 and declination delta_0 of the north pole
in the ICRF, linear in T (Julian centuries of TDB from J2000.0), with Jupiter's small
periodic terms (angles J_a..J_e, linear in T) that the 2015 report introduced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from beaminfer.errors import ScenarioError

ARCMIN_PER_RAD = 10800.0 / 3.141592653589793
RAD_PER_ARCMIN = 1.0 / ARCMIN_PER_RAD
SPEED_OF_LIGHT_KM_S = 299792.458
AU_KM = 149597870.7
#: Sun-Earth L2 distance beyond the Earth-Moon barycentre on the Sun line (geometry.ephemeris).
L2_DISTANCE_KM = 1.5e6
SECONDS_PER_DAY = 86400.0
#: FWHM of a Gaussian in units of its sigma, 2 sqrt(2 ln 2).
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
#: The design centre (x*, y*) of the paper's nominal off-axis 30 GHz beam, in telescope
#: direction cosines (Burigana et al. 2000, Table 1): 5.62 deg off axis.
DESIGN_X_STAR = -5.76035e-2
DESIGN_Y_STAR = 7.91971e-2

# -- defaults shared by the commands and the library --------------------------------------
#: NUTS: chains, draws per chain, warmup iterations per chain.
NUTS_CHAINS = 4
NUTS_DRAWS = 1000
NUTS_WARMUP = 500
#: The convergence bar: split R-hat at most R_HAT_MAX, bulk and tail ESS at least
#: ESS_MIN, and no divergent transition (Vehtari et al. 2021).
R_HAT_MAX = 1.01
ESS_MIN = 400.0


@dataclass(frozen=True)
class Planet:
    """A planet's disc and its reference 30 GHz brightness temperatures."""

    name: str
    radius_eq_km: float
    radius_pol_km: float
    radius_eq_err_km: float
    radius_pol_err_km: float
    t_b_paper_k: float
    t_b_planck_k: float
    t_b_planck_err_k: float


PLANETS: dict[str, Planet] = {
    "jupiter": Planet("jupiter", 71492.0, 66854.0, 4.0, 10.0, 152.0, 144.9, 0.2),
    "saturn": Planet("saturn", 60268.0, 54364.0, 4.0, 10.0, 133.0, 140.0, 1.4),
}


@dataclass(frozen=True)
class PoleModel:
    """IAU north-pole orientation: alpha_0, delta_0 (deg) = a + b T + periodic terms.

    ``periodic`` holds (A_alpha, A_delta, theta_0, theta_dot) per term: alpha_0 gains
    A_alpha sin(theta), delta_0 gains A_delta cos(theta), theta = theta_0 + theta_dot T
    (deg, deg per Julian century).
    """

    alpha0_deg: float
    alpha_rate_deg_cy: float
    delta0_deg: float
    delta_rate_deg_cy: float
    periodic: tuple = ()


#: Archinal et al. (2018), Table 2 (IAU 2015).
POLES: dict[str, PoleModel] = {
    "jupiter": PoleModel(
        268.056595,
        -0.006499,
        64.495303,
        0.002413,
        (
            (0.000117, 0.000050, 99.360714, 4850.4046),
            (0.000938, 0.000404, 175.895369, 1191.9605),
            (0.001432, 0.000617, 300.323162, 262.5475),
            (0.000030, -0.000013, 114.012305, 6070.2476),
            (0.002150, 0.000926, 49.511251, 64.3000),
        ),
    ),
    "saturn": PoleModel(40.589, -0.036, 83.537, -0.004),
}


@dataclass(frozen=True)
class Ring:
    """One of Saturn's main rings: inner and outer radius (km) and normal optical depth."""

    name: str
    inner_km: float
    outer_km: float
    tau: float


#: Saturn's optically thick main rings, the B and A rings (radii: Cuzzi et al. 2009, in
#: "Saturn from Cassini-Huygens", ch. 15, Table 15.1; normal optical depths: round values
#: of the Cassini UVIS/VIMS occultation profiles, B ~ 1.5 (0.5 to > 5), A ~ 0.5). The C
#: ring (tau ~ 0.1) and the Cassini division (tau ~ 0.1) are left out: they hide and emit
#: a few % of what the A and B rings do (docs/planets.md).
SATURN_RINGS = (
    Ring("B", 91980.0, 117580.0, 1.5),
    Ring("A", 122170.0, 136775.0, 0.5),
)


@dataclass(frozen=True)
class PublishedTb:
    """A published disc brightness temperature (Rayleigh-Jeans K) of one planet in one band.

    ``err_k`` is the published 1-sigma error, None where no error could be read from a
    stored source; ``verified`` says whether ``t_b_k`` (and ``err_k``) were read from a
    stored copy of the cited publication (``False``: read from a secondary source or not
    read at all, named in ``source``); ``freq_eff_ghz`` is the band's effective frequency
    where the source gives one.
    """

    planet: str
    freq_ghz: float
    t_b_k: float
    err_k: float | None
    source: str
    source_key: str
    verified: bool
    freq_eff_ghz: float | None = None


_MARIS21 = (
    "Maris et al. 2021, A&A 647, A104 (Planck/LFI 2018 data release, 2009-2013 transits, "
    "22 radiometers; extends the 2013 and 2015 LFI calibration papers), abstract: RJ scale"
)
_W11_SECONDARY = (
    "Weiland et al. 2011, ApJS 192, 19 (WMAP 7-yr planets); value NOT read from the paper: "
    "taken from a secondary compilation citing its tables, no error given there"
)


def _lfi(planet_name: str, freq: float, t_b: float, err: float) -> PublishedTb:
    return PublishedTb(planet_name, freq, t_b, err, _MARIS21, "planck_lfi", True)


def _w11(planet_name: str, freq: float, freq_eff: float, t_b: float) -> PublishedTb:
    return PublishedTb(planet_name, freq, t_b, None, _W11_SECONDARY, "wmap", False, freq_eff)


#: Published disc brightness temperatures, keyed by (planet, nominal band frequency in GHz):
#: Planck-LFI at 30, 44, 70 GHz (Maris et al. 2021, read from the stored abstract; the
#: Saturn disc is fitted with a ring term), WMAP's Ka, Q, V bands at 33, 41, 61 GHz
#: (Weiland et al. 2011; Jupiter's from a secondary source, unverified, no errors; WMAP's
#: Saturn is a geometry-dependent model, not one disc value, and is left out). See
#: docs/planet_comparison.md.
PUBLISHED_TB: dict[tuple[str, float], PublishedTb] = {
    ("jupiter", 30.0): _lfi("jupiter", 30.0, 144.9, 0.2),
    ("jupiter", 44.0): _lfi("jupiter", 44.0, 159.8, 0.2),
    ("jupiter", 70.0): _lfi("jupiter", 70.0, 170.5, 0.2),
    ("saturn", 30.0): _lfi("saturn", 30.0, 140.0, 1.4),
    ("saturn", 44.0): _lfi("saturn", 44.0, 147.2, 1.2),
    ("saturn", 70.0): _lfi("saturn", 70.0, 150.2, 0.4),
    ("jupiter", 33.0): _w11("jupiter", 33.0, 33.11, 147.2),
    ("jupiter", 41.0): _w11("jupiter", 41.0, 40.92, 154.4),
    ("jupiter", 61.0): _w11("jupiter", 61.0, 60.41, 165.0),
}
#: Saturn's rings as Planck-LFI measured them at 30, 44, 70 GHz (Maris et al. 2021,
#: abstract: 9.2 +- 1.4, 12.6 +- 2.3, 16.2 +- 0.8 K), fitted with the disc to the 2009-2013
#: transits; the ring model of the simulator and the budget (``SATURN_RING_TB_K``).
PUBLISHED_RING_TB: dict[float, PublishedTb] = {
    30.0: _lfi("saturn_rings", 30.0, 9.2, 1.4),
    44.0: _lfi("saturn_rings", 44.0, 12.6, 2.3),
    70.0: _lfi("saturn_rings", 70.0, 16.2, 0.8),
}
#: Relative 1-sigma added in quadrature to Planck-LFI's ring errors where their values are
#: our ring model. Their errors are measurement errors of one effective ring brightness in
#: their ring geometry over 2009-2013 (rings nearly edge-on); ours applies it to another
#: geometry and epoch (e.g. B = -20 deg in 2006) with a simpler ring model: the A ring's
#: rounded tau = 0.5 (0.3-0.7 moves its opacity at B = -20 deg by +-15 %), the C ring and
#: Cassini division left out (a few %). The WMAP ring model (Weiland et al. 2011, read from
#: a secondary source only; 9.6, 11.3, 14.5 K at 33, 41, 61 GHz) differs from Planck-LFI's
#: values at the neighbouring bands by 4-11 %.
#: 20 % covers these (docs/planets.md).
RING_TB_MODEL_REL_SD = 0.20
#: Microwave brightness temperature (K) of an opaque ring (thermal emission plus scattered
#: planetary emission) per band (GHz): (central, 1-sigma) = (Planck-LFI's value, its error
#: and RING_TB_MODEL_REL_SD of the value in quadrature): 9.2 +- 2.3, 12.6 +- 3.4,
#: 16.2 +- 3.3 K at 30, 44, 70 GHz. The simulator takes the central value of the scenario's
#: ``targets.ring_frequency_ghz``, the budget the value and its error at its
#: ``ring_frequency_ghz``.
SATURN_RING_TB_K: dict[float, tuple[float, float]] = {
    f: (r.t_b_k, math.hypot(r.err_k, RING_TB_MODEL_REL_SD * r.t_b_k))
    for f, r in PUBLISHED_RING_TB.items()
}


def published_tb(planet_name: str, freq_ghz: float, source: str = "planck_lfi") -> PublishedTb:
    """The published disc T_b of a planet in a band of one source.

    Parameters
    ----------
    planet_name : str
        Planet name (case-insensitive).
    freq_ghz : float
        Nominal band frequency (GHz): 30, 44, 70 for ``"planck_lfi"``; 33, 41, 61 for
        ``"wmap"``.
    source : str
        ``"planck_lfi"`` or ``"wmap"``.

    Returns
    -------
    PublishedTb
        The record (check ``verified`` and ``err_k`` before using it as a reference).

    Raises
    ------
    beaminfer.errors.ScenarioError
        If the source has no value for that planet and band.
    """
    key = (str(planet_name).strip().lower(), float(freq_ghz))
    rec = PUBLISHED_TB.get(key)
    if rec is None or rec.source_key != source:
        have = sorted(
            f for (p, f), r in PUBLISHED_TB.items() if p == key[0] and r.source_key == source
        )
        raise ScenarioError(
            f"no published T_b from {source!r} for {planet_name!r} at {freq_ghz} GHz "
            f"(bands with a value: {have or 'none'})"
        )
    return rec


def planet(name: str) -> Planet:
    """Look up a planet by (case-insensitive) name; a clear error if unknown."""
    key = str(name).strip().lower()
    if key not in PLANETS:
        raise ScenarioError(f"unknown planet {name!r}: choose one of {sorted(PLANETS)}")
    return PLANETS[key]
