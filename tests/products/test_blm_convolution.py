"""The exported b_lm convolve a known sky as beaminfer's own CMB TOD does, by an independent code.

beaminfer's own TOD of the paper's Sect. 3.3 (:func:`beaminfer.studies.cmb.study.run_study`)
transforms the direction-cosine beam with ducc0 (``sht.experimental.analysis_2d``) and
convolves with ``ducc0.totalconvolve.Interpolator``. The independent path here is the
downstream user's: ``healpy.read_alm`` of ``export/blm_mean.fits``, the beam evaluated from
those b_lm by a Legendre recurrence written out in this file (no ducc0, no beaminfer), in
the frame the export documents (z_B the centroid, x_B = x_T projected there,
y_B = z_B x x_B), and a brute-force sum of sky x beam over the HEALPix pixels about each
pointing (the sky band-limited, so the b_lm beyond its lmax do not enter).
"""

from __future__ import annotations

import arviz as az
import healpy as hp
import numpy as np
import pytest

from beaminfer.constants import RAD_PER_ARCMIN

#: Band limit of the sky, HEALPix resolution of the sum, band limit of the exported b_lm.
L_SKY, NSIDE, L_BLM = 600, 1024, 1000


def legendre_parts(blm, lmax: int, mmax: int, cos_theta):
    """F_m(theta) = sum_l b_lm lambda_lm(cos theta), m = 0 ... mmax, so that
    B(theta, phi) = F_0 + 2 Re sum_{m > 0} F_m exp(i m phi).

    lambda_lm = Y_lm(theta, 0), the orthonormal associated Legendre functions with the
    Condon-Shortley phase, by the standard stable three-term recurrence in l.
    """
    ct = np.asarray(cos_theta, dtype=np.float64)
    st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
    parts = {}
    pmm = np.full_like(ct, 1.0 / np.sqrt(4.0 * np.pi))
    for m in range(mmax + 1):
        if m > 0:
            pmm = -pmm * st * np.sqrt((2 * m + 1) / (2 * m))
        i0 = m * (2 * lmax + 1 - m) // 2 + m  # healpy's index of (l = m, m)
        coef = blm[i0 : i0 + lmax + 1 - m]
        if not np.any(coef):
            continue
        acc = coef[0] * pmm
        if m < lmax:
            p0, p1 = pmm, ct * np.sqrt(2 * m + 3) * pmm
            acc = acc + coef[1] * p1
            for ell in range(m + 2, lmax + 1):
                a = np.sqrt((4 * ell * ell - 1) / (ell * ell - m * m))
                b = np.sqrt(((ell - 1) ** 2 - m * m) / (4 * (ell - 1) ** 2 - 1))
                p0, p1 = p1, a * (ct * p1 - b * p0)
                acc = acc + coef[ell - m] * p1
        parts[m] = acc
    return parts


def beam_from_parts(parts, phi):
    """B(theta, phi) of :func:`legendre_parts` (real beam: b_l,-m = (-1)^m conj b_lm)."""
    total = np.zeros(np.shape(phi))
    for m, f in parts.items():
        term = (f * np.exp(1j * m * phi)).real
        total += term if m == 0 else 2.0 * term
    return total


def test_legendre_recurrence_is_scipys_spherical_harmonics():
    """The test's own Y_lm sum against scipy's sph_harm_y, term by term (odd and even m)."""
    from scipy.special import sph_harm_y

    lmax, mmax = 40, 5
    rng = np.random.default_rng(3)
    blm = rng.normal(size=hp.Alm.getsize(lmax, mmax)) + 1j * rng.normal(
        size=hp.Alm.getsize(lmax, mmax)
    )
    blm[: lmax + 1] = blm[: lmax + 1].real
    theta, phi = rng.uniform(0, np.pi, 7), rng.uniform(0, 2 * np.pi, 7)
    ours = beam_from_parts(legendre_parts(blm, lmax, mmax, np.cos(theta)), phi)
    want = np.zeros(7)
    for m in range(mmax + 1):
        for ell in range(m, lmax + 1):
            t = blm[hp.Alm.getidx(lmax, ell, m)] * sph_harm_y(ell, m, theta, phi)
            want += t.real if m == 0 else 2.0 * t.real
    np.testing.assert_allclose(ours, want, rtol=1e-10, atol=1e-12)


def _frames(n: int, seed: int):
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, 3))
    z /= np.linalg.norm(z, axis=1)[:, None]
    x = rng.normal(size=(n, 3))
    x -= np.sum(x * z, axis=1)[:, None] * z
    x /= np.linalg.norm(x, axis=1)[:, None]
    return x, np.cross(z, x), z


# slow (issue 27, ~5 s): a HEALPix pixel sum at nside 1024 per pointing; the export's
# formats and m = 0 stay fast in test_export.py
@pytest.mark.slow
def test_exported_blm_convolve_the_sky_as_the_cmb_study_does(tmp_path):
    """Paper Table 2 elliptical beam off axis: the real-space sum with the exported b_lm
    equals run_study's TOD within 1e-3 of the TOD's rms at six arbitrary telescope
    orientations; psi off by 1 degree, a mirrored frame (y_B = x_B x z_B) or b_lm 0.5 %
    too large each miss by more (the check can fail)."""
    from beaminfer.formats.posterior import write_posterior
    from beaminfer.products.export.products import export_products
    from beaminfer.studies.cmb.convolve import beam_pointing, convolve_tod
    from beaminfer.studies.cmb.scan import ScanSamples
    from beaminfer.studies.cmb.sky import realise_sky_alm
    from beaminfer.studies.cmb.spectrum import load_cl
    from beaminfer.studies.cmb.study import TABLE2_ELLIPTICAL, gaussian_beam, run_study

    t2 = TABLE2_ELLIPTICAL
    x0, y0 = t2["x0"], t2["y0"]
    rng = np.random.default_rng(0)
    shape = (2, 40)  # a posterior narrow enough that its mean beam is the Table 2 beam
    post = {
        "sigma_arcmin": t2["sigma_arcmin"] + 1e-6 * rng.standard_normal(shape),
        "r": t2["r"] + 1e-8 * rng.standard_normal(shape),
        "eps_deg": t2["eps_deg"] + 1e-6 * rng.standard_normal(shape),
    }
    idata = az.from_dict(posterior=post)
    idata.posterior.attrs.update(model="elliptical", x_star_nominal=x0, y_star_nominal=y0)
    path = write_posterior(idata, tmp_path / "posterior_elliptical.nc")
    paths = export_products(tmp_path / "e", posteriors=[path], lmax=L_BLM, n_draws=1)
    blm, mmax = hp.read_alm(str(paths[0]), return_mmax=True)
    assert mmax >= 8

    n, n_direct = 64, 6
    x_t, y_t, z_t = _frames(n, seed=5)
    samples = ScanSamples(x_t, y_t, z_t, np.zeros(n, dtype=int), np.zeros(n))
    cl = load_cl().copy()
    cl[L_SKY + 1 :] = 0.0
    beam = gaussian_beam("elliptical", **t2)
    study = run_study(
        cl, samples, {"elliptical": beam}, lmax=L_SKY, mmax=min(mmax, 12), seed=7, nthreads=1
    )
    tod = study.tods["elliptical"]
    rms = float(np.sqrt(np.mean(tod**2)))

    sky = hp.alm2map(realise_sky_alm(cl, L_SKY, 7), NSIDE, lmax=L_SKY)
    omega_pix = hp.nside2pixarea(NSIDE)
    radius = 7.0 * t2["sigma_arcmin"] * np.sqrt(t2["r"]) * RAD_PER_ARCMIN
    variants = {"as exported": [], "psi + 1 deg": [], "psi - 1 deg": [], "mirrored": []}
    for i in range(n_direct):
        z_b = x0 * x_t[i] + y0 * y_t[i] + np.sqrt(1.0 - x0 * x0 - y0 * y0) * z_t[i]
        x_b = x_t[i] - (x_t[i] @ z_b) * z_b
        x_b /= np.linalg.norm(x_b)
        y_b = np.cross(z_b, x_b)
        pix = hp.query_disc(NSIDE, z_b, radius)
        v = np.array(hp.pix2vec(NSIDE, pix)).T
        parts = legendre_parts(blm, L_BLM, mmax, v @ z_b)
        phi = np.arctan2(v @ y_b, v @ x_b)
        for name, ph in (
            ("as exported", phi),
            ("psi + 1 deg", phi - np.deg2rad(1.0)),  # the beam turned by +1 deg
            ("psi - 1 deg", phi + np.deg2rad(1.0)),
            ("mirrored", -phi),
        ):
            variants[name].append(np.sum(sky[pix] * beam_from_parts(parts, ph)) * omega_pix)
        if i == 0:  # unit integral: b_00 = 1/sqrt(4 pi), the beam inside the disc
            assert np.sum(beam_from_parts(parts, phi)) * omega_pix == pytest.approx(1.0, abs=1e-4)
    miss = {
        k: float(np.max(np.abs(np.array(v) - tod[:n_direct]))) / rms for k, v in variants.items()
    }
    miss["b_lm x 1.005"] = (
        float(np.max(np.abs(1.005 * np.array(variants["as exported"]) - tod[:n_direct]))) / rms
    )
    assert miss["as exported"] < 1e-3, miss
    # The same b_lm through ducc0's totalconvolve (beaminfer's convolve_tod and pointing)
    # equal the real-space sum to far better: what is left above is the closed form's
    # small-angle b_lm against the study's exact transform (the off-axis projection's odd m).
    theta, phi_p, psi = beam_pointing(x_t[:n_direct], y_t[:n_direct], z_t[:n_direct], x0, y0)
    m_c = min(mmax, L_SKY)
    same = convolve_tod(
        realise_sky_alm(cl, L_SKY, 7),
        hp.resize_alm(blm, L_BLM, mmax, L_SKY, m_c),
        L_SKY,
        m_c,
        theta,
        phi_p,
        psi,
        nthreads=1,
    )
    miss["ducc0 on the exported b_lm"] = (
        float(np.max(np.abs(same - np.array(variants["as exported"])))) / rms
    )
    print(  # the figures of docs/pipelines.md (pytest -s)
        "max |TOD - run_study| / rms(TOD): " + ", ".join(f"{k} {v:.2e}" for k, v in miss.items())
    )
    assert miss["ducc0 on the exported b_lm"] < 1e-4
    for name in ("psi + 1 deg", "psi - 1 deg", "mirrored", "b_lm x 1.005"):
        assert miss[name] > 1e-3, (name, miss)
