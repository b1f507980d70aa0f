"""JPL Horizons VECTORS tables written in Horizons' own layout, for the tests that read
spacecraft ephemerides (geometry, the ephemeris command, the timeline import)."""

from __future__ import annotations

import astropy.units as u
from astropy.coordinates import ICRS, BarycentricMeanEcliptic, CartesianRepresentation
from astropy.time import Time

from beaminfer.formats.ephemeris_tables import AU_KM


def to_icrs(ecl_km):
    """Positions (km, rows) in the J2000 mean ecliptic, as ICRS (astropy)."""
    rep = CartesianRepresentation(ecl_km.T * u.km)
    c = BarycentricMeanEcliptic(rep, equinox="J2000").transform_to(ICRS())
    return c.cartesian.xyz.to_value(u.km).T


def write_horizons(
    path,
    jd,
    pos_km,
    vel_km_s=None,
    *,
    frame="ICRF",
    centre="Solar System Barycenter (0)",
    units="KM-S",
    time_col="JDTDB",
):
    """A Horizons VECTORS CSV table, in its layout."""
    scale_km, scale_s = {"KM-S": (1, 1), "KM-D": (1, 86400), "AU-D": (AU_KM, 86400)}[units]
    head = [
        "*" * 79,
        "Ephemeris / WWW_USER Wed Dec 23 20:00:00 2026 Pasadena, USA      / Horizons",
        "*" * 79,
        "Target body name: Test spacecraft (-999)         {source: beaminfer}",
        f"Center body name: {centre}     {{source: DE441}}",
        "Center-site name: BODY CENTER",
        "*" * 79,
        f"Start time      : A.D. {Time(jd[0], format='jd', scale='tdb').isot} TDB",
        "*" * 79,
        f"Output units    : {units}",
        "Calendar mode   : Mixed Julian/Gregorian",
        "Output type     : GEOMETRIC cartesian states",
        "Output format   : 2 (position and velocity)",
        f"Reference frame : {frame}",
        "*" * 79,
        f"{time_col}, Calendar Date (TDB), X, Y, Z, VX, VY, VZ,"
        if vel_km_s is not None
        else f"{time_col}, Calendar Date (TDB), X, Y, Z,",
        "*" * 79,
        "$$SOE",
    ]
    rows = []
    cal = Time(jd, format="jd", scale="tdb").strftime("A.D. %Y-%b-%d %H:%M:%S.0000")
    for i in range(len(jd)):
        cells = [f"{jd[i]:.9f}", cal[i]]
        cells += [f"{v / scale_km:.16E}" for v in pos_km[i]]
        if vel_km_s is not None:
            cells += [f"{v / scale_km * scale_s:.16E}" for v in vel_km_s[i]]
        rows.append(", ".join(cells) + ",")
    tail = ["$$EOE", "*" * 79, "Coordinate system description: ..."]
    path.write_text("\n".join(head + rows + tail) + "\n")
    return path
