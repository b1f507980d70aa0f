"""The window function's files: healpy FITS, a text window, a CSV table, a figure, a JSON summary.

Every file records the package version and the inputs' SHA-256 checksums, and is
written atomically (:mod:`beaminfer.formats.files`).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from beaminfer import __version__
from beaminfer.errors import BeamInferError
from beaminfer.formats.files import (
    refuse_existing,
    write_atomic,
    write_json_atomic,
    write_text_atomic,
)
from beaminfer.formats.provenance import version_record
from beaminfer.formats.window_files import (
    NORMALISATION,
    PIXEL_WINDOW,
    WindowFile,
    WindowMeta,
    write_window_fits,
    write_window_text,
)
from beaminfer.products.window.compute import (
    BANDS,
    BL2_FLOOR,
    SIMULTANEOUS_LEVEL,
)

#: The files :func:`write_window` writes, in order.
OUTPUT_NAMES = (
    "window.fits",
    "window.csv",
    "window.png",
    "window.txt",
    "window.json",
)
_STATS = ("median", *(f"{side}{name}" for name, _, _ in BANDS for side in ("lo", "hi")))


def table_columns(result) -> dict:
    """The window table's columns, in order.

    Parameters
    ----------
    result : WindowResult
        A window (:func:`beaminfer.products.window.pipeline.window_pipeline`).

    Returns
    -------
    dict
        Column name -> array: ``L``, ``BL_MEDIAN``, ``BL_LO68`` ... ``BL_HI95``,
        ``BL2_MEDIAN`` ... ``BL2_HI95``, ``FRAC_ERR_BL2``, ``BL2_SLO95``, ``BL2_SHI95``
        (the simultaneous 95 % band), and ``BL_TRUE``, ``BL2_TRUE`` where the input beam
        is known.
    """
    st = result.stats
    cols = {"L": st.ell.astype(np.int64)}
    for prefix, q in (("BL", st.bl), ("BL2", st.bl2)):
        for k in _STATS:
            cols[f"{prefix}_{k.upper()}"] = q[k]
    cols["FRAC_ERR_BL2"] = st.frac_err_bl2
    cols["BL2_SLO95"], cols["BL2_SHI95"] = st.bl2["slo95"], st.bl2["shi95"]
    if result.truth is not None:
        cols["BL_TRUE"] = result.truth
        cols["BL2_TRUE"] = result.truth**2
    return cols


def _provenance_lines(result) -> list[str]:
    lines = [f"beaminfer_version = {__version__}"]
    for i, rec in enumerate(result.inputs, 1):
        lines.append(f"input {i} = {rec['path']} sha256 = {rec['sha256']}")
    s = result.settings
    lines.append(
        f"lmax = {s['lmax']}, n_draws = {result.n_draws}, "
        f"sidelobe_fraction = {s['sidelobe_fraction']}, "
        f"sidelobe_rel_error = {s['sidelobe_rel_error']}"
    )
    return lines


def window_file(result):
    """The window result as the format layer's record (:mod:`beaminfer.formats.window_files`).

    Parameters
    ----------
    result : WindowResult
        See :func:`table_columns`.

    Returns
    -------
    beaminfer.formats.window_files.WindowFile
        The median B_l, the band table, the 1-sigma eigenmodes, cov(B_l) and the metadata
        (LMAX, normalisation, pixel window, beam model, inputs with checksums, version,
        scenario, seeds, the sidelobe settings).
    """
    st, s = result.stats, result.settings
    cards = []
    f_sl = s["sidelobe_fraction"]
    cards.append(("FSL", -1.0 if f_sl is None else float(f_sl), "sidelobe fraction (-1: none)"))
    side = s.get("sidelobes")
    if side:
        cards.append(("FSLERR", side["f_sl_sd"], "1-sigma error of FSL (drawn per draw)"))
        cards.append(("SLTREAT", side["treatment"], "B_l(sidelobes): model or far"))
        rad = side["radius_arcmin"]
        cards.append(("MBRADAM", -1.0 if rad is None else rad, "main-beam radius, arcmin"))
        if side["f_grid"] is not None:
            cards.append(("FSLGRID", side["f_grid"], "part of FSL in the model's grid"))
    for key, name in (("CENTX", "centroid_x_star"), ("CENTY", "centroid_y_star")):
        if name in s:
            cards.append((key, float(s[name]), f"{name} (direction cosine)"))
    prov = result.provenance
    seeds = {"window": int(s.get("seed", 0))}
    if prov.get("sample_seed") is not None:
        seeds["sample"] = int(prov["sample_seed"])
    meta = WindowMeta(
        lmax=int(s["lmax"]),
        model=str(s["model"]),
        n_draws=int(result.n_draws),
        version=__version__,
        scenario=str(prov.get("scenario", "")),
        seeds=seeds,
        inputs=tuple((str(r["path"]), str(r.get("sha256", ""))) for r in result.inputs),
        l_floor=int(st.l_floor) if st.floor_reached else None,
        label=str(prov.get("label", "BEAM")),
        cards=tuple(cards),
    )
    return WindowFile(
        bl=st.bl["median"],
        bands=table_columns(result),
        modes=st.modes,
        eigenvalues=st.eigenvalues,
        covariance=st.covariance,
        meta=meta,
    )


def write_fits(path, result, *, force: bool = True) -> Path:
    """``window.fits`` in healpy's layout (``healpy.read_cl(path)`` is the median B_l).

    Parameters
    ----------
    path : path-like
        Output file.
    result : WindowResult
        See :func:`table_columns`.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``. The HDUs: :func:`beaminfer.formats.window_files.window_hdus`.
    """
    return write_window_fits(path, window_file(result), force=force)


def write_text_window(path, result, *, force: bool = True) -> Path:
    """``window.txt``: ``ell B_ell dB_1 ... dB_n``, ``#`` metadata (``numpy.loadtxt`` reads it).

    Parameters
    ----------
    path : path-like
        Output file.
    result : WindowResult
        See :func:`table_columns`.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    st = result.stats
    lines = [
        "variance_fraction = " + " ".join(f"{f:.6f}" for f in st.variance_fraction),
        f"definition: {result.settings.get('definition', '')}",
    ]
    return write_window_text(path, window_file(result), lines, force=force)


def _csv(header: list[str], columns: dict) -> str:
    buf = io.StringIO()
    for line in header:
        buf.write(f"# {line}\n")
    buf.write(",".join(columns) + "\n")
    arr = np.column_stack([np.asarray(v, dtype=np.float64) for v in columns.values()])
    for row in arr:
        buf.write(f"{int(row[0])}," + ",".join(f"{x + 0.0:.10e}" for x in row[1:]) + "\n")
    return buf.getvalue()


def window_csv(result) -> str:
    """The window table as CSV text, provenance in ``#`` comment lines.

    Parameters
    ----------
    result : WindowResult
        See :func:`table_columns`.

    Returns
    -------
    str
        The CSV text.
    """
    return _csv(_provenance_lines(result), table_columns(result))


def plot_window(result):
    """Figure: B_l^2 with its 68/95 % bands (and the true beam's), and sd(B_l^2)/B_l^2.

    Parameters
    ----------
    result : WindowResult
        See :func:`table_columns`.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels sharing the l axis.
    """
    from matplotlib.figure import Figure

    st, truth = result.stats, result.truth
    ell, q = st.ell, st.bl2
    fig = Figure(figsize=(8, 9), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, height_ratios=[1.4, 1, 1])
    ax1.fill_between(ell, q["lo95"], q["hi95"], color="C0", alpha=0.2, lw=0, label="95 %")
    ax1.fill_between(ell, q["lo68"], q["hi68"], color="C0", alpha=0.4, lw=0, label="68 %")
    ax1.plot(ell, q["median"], color="C0", lw=1.2, label="median")
    for k, key in enumerate(("slo95", "shi95")):
        ax1.plot(ell, q[key], color="C0", lw=0.6, ls=":", label=None if k else "simult. 95 %")
    if truth is not None:
        ax1.plot(ell, truth**2, color="k", ls="--", lw=1, label="input beam")
    ax1.axhline(BL2_FLOOR, color="0.5", lw=0.6, ls=":")
    ax1.set_yscale("log")
    ax1.set_ylim(max(1e-6, 0.3 * float(q["lo95"][-1])), 1.5)
    ax1.set_ylabel("B_l^2")
    ax1.set_title(f"beam window function ({st.n_draws} posterior draws)")
    ax1.legend(fontsize=8, loc="lower left")
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = {k: v / q["median"] - 1.0 for k, v in q.items()}
    ax2.fill_between(ell, rel["lo95"], rel["hi95"], color="C0", alpha=0.2, lw=0)
    ax2.fill_between(ell, rel["lo68"], rel["hi68"], color="C0", alpha=0.4, lw=0)
    ax2.axhline(0.0, color="C0", lw=1)
    for key in ("slo95", "shi95"):
        ax2.plot(ell, rel[key], color="C0", lw=0.6, ls=":")
    if truth is not None:
        with np.errstate(invalid="ignore", divide="ignore"):
            ax2.plot(ell, truth**2 / q["median"] - 1.0, color="k", ls="--", lw=1)
    ax2.set_ylabel("B_l^2 / median - 1")
    ax3.plot(ell[1:], st.frac_err_bl2[1:], color="C1")
    for ax in (ax2, ax3):
        ax.axvline(st.l_floor, color="0.5", lw=0.6, ls=":")
    ax3.set_yscale("log")
    ax3.set_xlabel("multipole l")
    ax3.set_ylabel("sd(B_l^2) / B_l^2")
    return fig


def window_summary(result) -> dict:
    """The JSON summary: version, inputs with checksums, settings, key numbers.

    Parameters
    ----------
    result : WindowResult
        See :func:`table_columns`.

    Returns
    -------
    dict
        Ready for ``json.dump``.
    """
    st = result.stats
    floor = int(st.l_floor) if st.floor_reached else None
    at = [int(x) for x in (100, 300, 600, 1000, floor) if x is not None and x <= st.ell[-1]]
    return {
        **version_record(),
        "product": "beam window function",
        "inputs": list(result.inputs),
        "settings": result.settings,
        "lmax": int(st.ell[-1]),
        "n_draws": st.n_draws,
        "bl2_floor": BL2_FLOOR,
        "l_bl2_floor": floor,
        "bl2_floor_reached": bool(st.floor_reached),
        "conventions": {
            "normalisation": NORMALISATION,
            "pixel_window": PIXEL_WINDOW,
            "window.fits": "HDU 1 WINDOW: TEMPERATURE = median B_l, l = 0 ... lmax "
            "(healpy.read_cl); BANDS: L and the band columns; BEAMWF_<c>X<c>: BL (Planck "
            "RIMO); EIGENMODES: image (NMODES, lmax + 1) of dB_i; COVARIANCE: cov(B_l)",
            "window.txt": "ell B_ell dB_1 ... dB_n (numpy.loadtxt); B + sum a_i dB_i, "
            "a_i ~ N(0, 1), is a draw",
        },
        "at_l": {
            str(x): {
                "bl2_median": float(st.bl2["median"][x]),
                "bl2_ci68": [float(st.bl2["lo68"][x]), float(st.bl2["hi68"][x])],
                "bl2_ci95": [float(st.bl2["lo95"][x]), float(st.bl2["hi95"][x])],
                "bl2_simultaneous95": [float(st.bl2["slo95"][x]), float(st.bl2["shi95"][x])],
                "frac_err_bl2": float(st.frac_err_bl2[x]),
            }
            for x in sorted(set(at))
        },
        "simultaneous_95": {
            "level": SIMULTANEOUS_LEVEL,
            "c": _c_record(st.simultaneous_c),
            "rule": result.simultaneous_rule,
            "columns": ["BL2_SLO95", "BL2_SHI95"],
        },
        "eigenmodes": {
            "eigenvalues": [float(w) for w in st.eigenvalues],
            "variance_fraction": [float(f) for f in st.variance_fraction],
        },
        "truth": result.truth_check,
        "notes": list(result.notes),
        "outputs": list(OUTPUT_NAMES),
    }


def check_out(out_dir, force: bool) -> Path:
    """The output folder, refused before any work if it is a file or holds outputs.

    Parameters
    ----------
    out_dir : path-like
        The folder (made later, when the products are written).
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    BeamInferError
        ``out_dir`` is not a folder, or an output exists and not ``force``.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BeamInferError(f"--out: not a folder: {out}")
    refuse_existing([out / name for name in OUTPUT_NAMES], force)
    return out


def _c_record(c):
    """c of the simultaneous band for JSON: a float, or one per model (an envelope)."""
    if isinstance(c, tuple | list):
        return [float(x) for x in c]
    return float(c)


def write_window(result, out, *, force: bool = False) -> list[Path]:
    """Write the five window products into ``out``.

    ``window.fits`` (healpy/RIMO layout, eigenmodes, covariance), ``window.csv`` (the band
    table), ``window.png``, ``window.txt`` (``ell B_ell dB_1 ... dB_n``) and ``window.json``.

    Parameters
    ----------
    result : WindowResult
        See :func:`table_columns`.
    out : path-like
        Output folder (made if missing).
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    list of Path
        The files of :data:`OUTPUT_NAMES`, in order.
    """
    out = Path(out)
    paths = [out / name for name in OUTPUT_NAMES]
    write_fits(paths[0], result, force=force)
    write_text_atomic(paths[1], window_csv(result), force=force)
    fig = plot_window(result)
    fig.text(0.995, 0.002, f"beaminfer {__version__}", ha="right", va="bottom", fontsize=6)
    meta = {
        "Software": f"beaminfer {__version__}",
        "Source": "; ".join(f"{r['path']} sha256 {r['sha256']}" for r in result.inputs),
    }
    write_atomic(
        paths[2], lambda p: fig.savefig(p, format="png", dpi=120, metadata=meta), force=force
    )
    write_text_window(paths[3], result, force=force)
    write_json_atomic(paths[4], window_summary(result), force=force)
    return paths
