"""The beam window B_l in the field's file layouts: healpy FITS, Planck RIMO, whitespace text.

``window.fits``
    HDU 1 ``WINDOW``: one column ``TEMPERATURE``, the posterior median B_l for
    l = 0 ... LMAX, no gaps, B_0 = 1 (what ``healpy.read_cl`` returns and NaMaster's
    ``beam=`` takes); HDU 2 ``BANDS``: ``L`` and the named band columns; HDU 3
    ``BEAMWF_<label>X<label>``: column ``BL``, the Planck RIMO layout; HDU 4
    ``EIGENMODES``: image (NMODES, LMAX + 1), row i the 1-sigma mode dB_(i+1) of
    cov(B_l); HDU 5 ``COVARIANCE``: image (LMAX + 1, LMAX + 1), cov(B_l) over the
    posterior draws. Every HDU header carries the same provenance cards (``LMAX``,
    ``BLNORM``, ``PIXWIN``, ``BEAMMOD``, ``INP<n>``/``SHA<n>``, ``BEAMINF``, ``SCENARIO``,
    ``SEED``...).
``window.txt``
    ``ell B_ell dB_1 ... dB_n`` as whitespace columns under ``#`` lines with the same
    metadata (``numpy.loadtxt`` reads it; pspy's ``read_beam_file`` layout, as ACT's and
    WMAP's beam files): B + sum_i a_i dB_i with a_i ~ N(0, 1) is a draw of B_l.

:func:`read_window_fits` reads this layout and the one written before it (HDU 1 a
table whose first column was ``L``, then ``BL_MEDIAN`` ...).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_atomic, write_text_atomic
from beaminfer.formats.names import header_text

#: The normalisation every window product states.
NORMALISATION = "B_0 = 1 (beam normalised to unit integral over the sphere)"
#: What every window product says of the pixel window.
PIXEL_WINDOW = "not included (multiply by healpy.pixwin(nside) for a pixelised map)"
#: The extension names of ``window.fits``, in order.
HDU_NAMES = ("WINDOW", "BANDS", "BEAMWF", "EIGENMODES", "COVARIANCE")


class WindowFileError(BeamInferError):
    """A window file is missing, unreadable or not in a known layout."""


@dataclass(frozen=True)
class WindowMeta:
    """What every window file states about its B_l.

    Attributes
    ----------
    lmax : int
        Largest multipole.
    model : str
        The beam model.
    n_draws : int
        Posterior draws the window was computed from.
    version : str
        beaminfer's version.
    scenario : str
        The scenario's name ("" where none is embedded).
    seeds : dict
        Named seeds (``window``: the f_sl draws; ``sample``: the sampler's), ints.
    inputs : tuple of (str, str)
        The posterior files and their SHA-256.
    l_floor : int or None
        First l where the median B_l^2 <= 1e-3 (None: not reached by lmax).
    label : str
        The channel label of the Planck RIMO extension (``BEAMWF_<label>X<label>``).
    cards : tuple of (str, object, str)
        Further FITS header cards (key, value, comment), also written as ``#`` lines.
    """

    lmax: int
    model: str
    n_draws: int
    version: str
    scenario: str = ""
    seeds: dict = field(default_factory=dict)
    inputs: tuple = ()
    l_floor: int | None = None
    label: str = "BEAM"
    cards: tuple = ()


@dataclass(frozen=True)
class WindowFile:
    """A window product's content.

    Attributes
    ----------
    bl : numpy.ndarray, shape (lmax + 1,)
        The posterior median B_l, B_0 = 1.
    bands : dict of numpy.ndarray
        Named columns of the ``BANDS`` table (``L`` first where present).
    modes : numpy.ndarray, shape (lmax + 1, n_modes), or None
        The 1-sigma eigenmodes dB_i of cov(B_l) (sqrt(eigenvalue) x unit eigenvector).
    eigenvalues : numpy.ndarray, shape (n_modes,), or None
        Their eigenvalues.
    covariance : numpy.ndarray, shape (lmax + 1, lmax + 1), or None
        cov(B_l) over the posterior draws.
    meta : WindowMeta or None
        The provenance (None from a file of the earlier layout).
    """

    bl: np.ndarray
    bands: dict
    modes: np.ndarray | None
    eigenvalues: np.ndarray | None
    covariance: np.ndarray | None
    meta: WindowMeta | None


def _label(text: str) -> str:
    lab = re.sub(r"[^A-Z0-9]", "", str(text).upper())[:20]
    return lab or "BEAM"


def meta_cards(meta: WindowMeta) -> list[tuple[str, object, str]]:
    """The header cards of ``meta``: (key, value, comment), in order.

    Parameters
    ----------
    meta : WindowMeta
        The provenance.

    Returns
    -------
    list of tuple
        FITS cards (the text window writes them as ``# KEY = value / comment``).
    """
    cards = [
        ("LMIN", 0, "first multipole"),
        ("LMAX", int(meta.lmax), "last multipole (no gaps from LMIN)"),
        ("BLNORM", "B_0 = 1", "unit beam integral over the sphere"),
        ("PIXWIN", False, "pixel window included"),
        ("POLAR", "none", "temperature beam window only"),
        ("BEAMMOD", str(meta.model)[:68], "beam model"),
        ("WINDEF", "azimuthal mean", "B_l of the beam averaged over psi about its centroid"),
        ("NDRAWS", int(meta.n_draws), "posterior draws"),
        ("LFLOOR", -1 if meta.l_floor is None else int(meta.l_floor), "first l: B_l^2<=1e-3"),
        ("BEAMINF", str(meta.version), "beaminfer version"),
        ("SCENARIO", header_text(meta.scenario)[:68], "scenario name"),
    ]
    for k, v in meta.seeds.items():
        key = "SEED" if k == "window" else f"SEED{_label(k)[:4]}"
        cards.append((key, int(v), f"seed: {k}"))
    cards.append(("NINPUT", len(meta.inputs), "posterior files"))
    for i, (path, sha) in enumerate(meta.inputs, 1):
        cards.append((f"INP{i}", header_text(path)[-68:], f"posterior file {i}"))
        cards.append((f"SHA{i}", str(sha), f"sha256 of INP{i}"))
    cards.extend((str(k), v, str(c)) for k, v, c in meta.cards)
    return cards


def _card(key: str, value, comment: str):
    """A FITS card whose comment is cut to fit 80 characters (no truncation warning)."""
    from astropy.io import fits

    bare = len(fits.Card(key, value).image.rstrip())
    return fits.Card(key, value, comment[: max(0, 80 - max(bare, 30) - 3)])


def _header(hdu, meta: WindowMeta) -> None:
    h = hdu.header
    for key, value, comment in meta_cards(meta):
        h.append(_card(key, value, comment))
    h["COMMENT"] = "Beam window function B_l, " + NORMALISATION
    h["COMMENT"] = "Pixel window " + PIXEL_WINDOW


def window_hdus(win: WindowFile):
    """The HDUs of ``window.fits`` (see the module docstring).

    Parameters
    ----------
    win : WindowFile
        The content (``meta`` required).

    Returns
    -------
    astropy.io.fits.HDUList
        Primary, ``WINDOW``, ``BANDS``, ``BEAMWF_...``, ``EIGENMODES``, ``COVARIANCE`` (the
        last two where ``win`` has them).

    Raises
    ------
    WindowFileError
        B_l of the wrong length, or a band column, mode or covariance of another shape.
    """
    from astropy.io import fits

    meta = win.meta
    if meta is None:
        raise WindowFileError("a window file needs its metadata (WindowMeta)")
    n = int(meta.lmax) + 1
    bl = np.asarray(win.bl, dtype=np.float64)
    if bl.shape != (n,):
        raise WindowFileError(f"B_l has shape {bl.shape}, expected ({n},) for lmax {meta.lmax}")
    for k, v in win.bands.items():
        if np.shape(v) != (n,):
            raise WindowFileError(f"band column {k} has shape {np.shape(v)}, expected ({n},)")
    primary = fits.PrimaryHDU()
    _header(primary, meta)
    hdus = [primary]
    tab = fits.BinTableHDU.from_columns(
        [fits.Column(name="TEMPERATURE", format="D", array=bl)], name="WINDOW"
    )
    hdus.append(tab)
    cols = [
        fits.Column(name=k, format="K" if k == "L" else "D", array=np.asarray(v))
        for k, v in win.bands.items()
    ]
    if cols:
        hdus.append(fits.BinTableHDU.from_columns(cols, name="BANDS"))
    lab = _label(meta.label)
    rimo = fits.BinTableHDU.from_columns(
        [fits.Column(name="BL", format="D", array=bl)], name=f"BEAMWF_{lab}X{lab}"
    )
    hdus.append(rimo)
    if win.modes is not None:
        modes = np.asarray(win.modes, dtype=np.float64)
        if modes.ndim != 2 or modes.shape[0] != n:
            raise WindowFileError(f"modes have shape {modes.shape}, expected ({n}, n_modes)")
        img = fits.ImageHDU(np.ascontiguousarray(modes.T), name="EIGENMODES")
        img.header["NMODES"] = (modes.shape[1], "eigenmodes dB_i (rows)")
        img.header["COMMENT"] = "row i: dB_(i+1) = sqrt(eigenvalue) * unit eigenvector of cov(B_l)"
        img.header["COMMENT"] = "B_l + sum_i a_i dB_i, a_i ~ N(0, 1), is a draw of B_l"
        if win.eigenvalues is not None:
            for i, w in enumerate(np.asarray(win.eigenvalues, dtype=np.float64), 1):
                img.header[f"EIGVAL{i}"] = (float(w), f"eigenvalue of mode {i}")
        hdus.append(img)
    if win.covariance is not None:
        cov = np.asarray(win.covariance, dtype=np.float64)
        if cov.shape != (n, n):
            raise WindowFileError(f"covariance has shape {cov.shape}, expected ({n}, {n})")
        img = fits.ImageHDU(cov, name="COVARIANCE")
        img.header["COMMENT"] = "cov(B_l, B_l') over the posterior draws, l, l' = 0 ... LMAX"
        hdus.append(img)
    for h in hdus[1:]:
        _header(h, meta)
    return fits.HDUList(hdus)


def write_window_fits(path, win: WindowFile, *, force: bool = True) -> Path:
    """Write ``window.fits`` atomically (``healpy.read_cl(path)`` gives B_l).

    Parameters
    ----------
    path : path-like
        The file.
    win : WindowFile
        The content.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    hdul = window_hdus(win)
    return write_atomic(path, lambda p: hdul.writeto(p, overwrite=True), force=force)


def _meta_from_header(h) -> WindowMeta:
    inputs = tuple((str(h[f"INP{i}"]), str(h[f"SHA{i}"])) for i in range(1, int(h["NINPUT"]) + 1))
    seeds = {}
    for key in h:
        if key == "SEED":
            seeds["window"] = int(h[key])
        elif key.startswith("SEED"):
            seeds[h.comments[key].removeprefix("seed: ")] = int(h[key])
    lf = int(h.get("LFLOOR", -1))
    return WindowMeta(
        lmax=int(h["LMAX"]),
        model=str(h.get("BEAMMOD", "")),
        n_draws=int(h.get("NDRAWS", 0)),
        version=str(h.get("BEAMINF", "")),
        scenario=str(h.get("SCENARIO", "")),
        seeds=seeds,
        inputs=inputs,
        l_floor=None if lf < 0 else lf,
    )


def read_window_fits(path) -> WindowFile:
    """Read a ``window.fits`` of this layout or of the earlier one.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    WindowFile
        B_l, bands, modes, eigenvalues, covariance and metadata. From the earlier layout
        (one table ``WINDOW``, ``L`` first, then ``BL_MEDIAN`` ...): ``bl`` its
        ``BL_MEDIAN``, ``bands`` all its columns, no modes, covariance or metadata.

    Raises
    ------
    WindowFileError
        Missing, unreadable, or neither layout.
    """
    from astropy.io import fits

    path = Path(path)
    if not path.is_file():
        raise WindowFileError(f"no window file: {path}")
    try:
        with fits.open(path) as hdul:
            names = [h.name for h in hdul]
            tab = hdul[1]
            cols = list(tab.columns.names) if hasattr(tab, "columns") else []
            if cols[:1] == ["L"] and "BL_MEDIAN" in cols:  # the earlier layout
                bands = {k: np.array(tab.data[k]) for k in cols}
                return WindowFile(np.array(tab.data["BL_MEDIAN"]), bands, None, None, None, None)
            if cols[:1] != ["TEMPERATURE"]:
                raise WindowFileError(
                    f"{path}: HDU 1 has columns {cols[:3]}..., neither TEMPERATURE "
                    "(this layout) nor L, BL_MEDIAN (the earlier one)"
                )
            bl = np.array(tab.data["TEMPERATURE"], dtype=np.float64)
            bands = {}
            if "BANDS" in names:
                b = hdul["BANDS"]
                bands = {k: np.array(b.data[k]) for k in b.columns.names}
            modes = eig = cov = None
            if "EIGENMODES" in names:
                e = hdul["EIGENMODES"]
                modes = np.array(e.data, dtype=np.float64).T
                k = int(e.header["NMODES"])
                if f"EIGVAL{k}" in e.header:
                    eig = np.array([float(e.header[f"EIGVAL{i}"]) for i in range(1, k + 1)])
            if "COVARIANCE" in names:
                cov = np.array(hdul["COVARIANCE"].data, dtype=np.float64)
            meta = _meta_from_header(tab.header)
    except (OSError, KeyError, ValueError, TypeError, IndexError) as exc:
        raise WindowFileError(f"{path}: not a readable window file ({exc})") from None
    return WindowFile(bl, bands, modes, eig, cov, meta)


def _text_value(value) -> str:
    if isinstance(value, bool):
        return "T" if value else "F"
    return str(value)


def window_text(win: WindowFile, extra_lines=()) -> str:
    """The whitespace text window ``ell B_ell dB_1 ... dB_n`` with ``#`` metadata.

    Parameters
    ----------
    win : WindowFile
        The content (``meta`` required; ``modes`` optional).
    extra_lines : sequence of str
        Further ``#`` lines (notes).

    Returns
    -------
    str
        Text ``numpy.loadtxt`` reads: column 0 the multipole (integers 0 ... LMAX),
        column 1 the median B_l (B_0 = 1), columns 2 ... the 1-sigma eigenmodes dB_i.
    """
    meta = win.meta
    if meta is None:
        raise WindowFileError("a window file needs its metadata (WindowMeta)")
    modes = np.zeros((len(win.bl), 0)) if win.modes is None else np.asarray(win.modes)
    k = modes.shape[1]
    buf = io.StringIO()
    buf.write("# beaminfer beam window function\n")
    buf.write(f"# normalisation: {NORMALISATION}\n")
    buf.write(f"# pixel window: {PIXEL_WINDOW}\n")
    buf.write(
        "# columns: ell, B_ell (posterior median)" + (f", dB_1 ... dB_{k}" if k else "") + "\n"
    )
    if k:
        buf.write(
            "# dB_i = sqrt(eigenvalue_i) * unit eigenvector_i of cov(B_ell) over the posterior "
            "draws; B_ell + sum_i a_i dB_i, a_i ~ N(0, 1), is a draw\n"
        )
        if win.eigenvalues is not None:
            buf.write("# eigenvalues = " + " ".join(f"{w:.8e}" for w in win.eigenvalues) + "\n")
    for key, value, comment in meta_cards(meta):
        buf.write(f"# {key} = {_text_value(value)} / {comment}\n")
    for line in extra_lines:
        buf.write(f"# {line}\n")
    ell = np.arange(len(win.bl))
    for i in range(len(ell)):
        row = " ".join(f"{x + 0.0: .12e}" for x in modes[i])
        buf.write(f"{ell[i]:6d} {win.bl[i] + 0.0:.15e}" + (f" {row}" if k else "") + "\n")
    return buf.getvalue()


def write_window_text(path, win: WindowFile, extra_lines=(), *, force: bool = True) -> Path:
    """Write :func:`window_text` atomically.

    Parameters
    ----------
    path : path-like
        The file.
    win : WindowFile
        The content.
    extra_lines : sequence of str
        Further ``#`` lines.
    force : bool
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.
    """
    return write_text_atomic(path, window_text(win, extra_lines), force=force)


def read_window_text(path) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Read a text window: (ell, B_ell, dB (lmax + 1, n), header cards).

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    tuple
        ``ell`` (int), ``B_ell``, the modes (shape (lmax + 1, n), n >= 0) and the ``#``
        ``KEY = value`` cards as strings.

    Raises
    ------
    WindowFileError
        Missing, or not ``ell B_ell ...`` columns from l = 0 without gaps.
    """
    path = Path(path)
    if not path.is_file():
        raise WindowFileError(f"no window file: {path}")
    try:
        data = np.loadtxt(path, ndmin=2)
    except ValueError as exc:
        raise WindowFileError(f"{path}: not whitespace columns ({exc})") from None
    ell = data[:, 0]
    if data.shape[1] < 2 or not np.array_equal(ell, np.arange(len(ell))):
        raise WindowFileError(f"{path}: expected columns ell B_ell ... with ell = 0, 1, 2, ...")
    cards = {}
    for line in path.read_text().splitlines():
        m = re.match(r"#\s*([A-Z][A-Z0-9_]*)\s*=\s*(.*?)\s*(/.*)?$", line)
        if m:
            cards[m.group(1)] = m.group(2)
    return ell.astype(np.int64), data[:, 1], data[:, 2:], cards
