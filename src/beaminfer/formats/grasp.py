"""TICRA GRASP files: grids (``.grd``) and far-field cuts (``.cut``), read and written.

This is the file format only: records, one tokenizer with the Fortran-float rule,
readers whose errors name the file and line, and atomic writers. What the numbers mean
as a beam (`beaminfer.instrument.grid_beam.GridBeam`, the straylight
`~beaminfer.studies.straylight.grasp_cut.CutPattern`) is built on top of it.

Grid files (see ``docs/beams.md``)::

    text lines ...                 header, repeated until a line starting with '++++'
    ++++
    KTYPE                          1 (the only type GRASP writes)
    NSET ICOMP NCOMP IGRID         number of sets, component type, 2 or 3, grid type
    IX IY                          centre offset of each set, NSET lines
    then, for each set:
    XS YS XE YE                    grid limits
    NX NY KLIMIT                   columns, rows, 0 = full rows / 1 = rows with limits
    [IS IN]                        (KLIMIT = 1 only) first column and count of row J
    F1re F1im F2re F2im [F3re F3im]   one line per point, X varying fastest

The grid points are ``X_i = DX*IX + XS + DX*(i-1)``, ``Y_j = DY*IY + YS + DY*(j-1)``
with ``DX = (XE-XS)/(NX-1)`` and ``DY = (YE-YS)/(NY-1)``. Angles are in degrees; u, v
grids (IGRID = 1) are dimensionless direction cosines.

Cut files (GRASP "spherical cut" output, one block per cut, to the end of the file;
see ``docs/straylight.md``)::

    <text line: any description>
    V_INI V_INC V_NUM C ICOMP ICUT NCOMP
    Re(E1) Im(E1) Re(E2) Im(E2) [Re(E3) Im(E3)]      <- V_NUM rows

- V_INI, V_INC (deg), V_NUM: the swept variable takes V_INI + i V_INC,
  i = 0 .. V_NUM-1; C (deg): the constant of the cut;
- ICUT: 1 = polar cut (theta swept at fixed phi = C; a negative theta is the point
  (|theta|, phi + 180)); 2 = conical cut (phi swept at fixed theta = C);
- ICOMP: 1 E_theta, E_phi; 2 E_rhc, E_lhc; 3 E_co, E_cx (Ludwig 3); 4 E_major,
  E_minor; 5-8 cross-polar ratios (not fields); 9 |E| and E_rhc/E_lhc;
- NCOMP: 2 for far fields, 3 for near fields (third component E_r).

Numbers: Fortran exponents with ``D`` (``1.0D-05``) or without the letter
(``0.1234-100`` for ``0.1234E-100``, as GRASP writes three-digit exponents) are read.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_atomic, write_text_atomic

__all__ = [
    "GraspFileError",
    "GraspGridError",
    "CutFileError",
    "IGRID_NAMES",
    "GraspGridSet",
    "GraspGrid",
    "GraspCut",
    "fortran_float",
    "read_grasp_grid",
    "write_grasp_grid",
    "read_cut_file",
    "format_cuts",
    "write_cut_file",
    "grid_to_uv",
    "uv_to_grid",
]


class GraspFileError(BeamInferError):
    """A GRASP file is malformed or uses an unsupported option."""


class GraspGridError(GraspFileError):
    """A GRASP grid file is malformed or uses an unsupported option."""


class CutFileError(GraspFileError):
    """A GRASP cut file is malformed or does not describe a full-sphere pattern."""


#: GRASP grid types (the IGRID record) and what the two grid variables X, Y are.
IGRID_NAMES: dict[int, str] = {
    1: "uv (X = u, Y = v direction cosines)",
    4: "elevation over azimuth (X = Az, Y = El, deg)",
    5: "elevation and azimuth (X = Az, Y = El, deg)",
    6: "azimuth over elevation (X = Az, Y = El, deg)",
    7: "theta-phi (X = phi, Y = theta, deg)",
}

#: Field-component types (ICOMP) whose power is |F1|^2 + |F2|^2 (+ |F3|^2).
ORTHOGONAL_ICOMP = {1: "E_theta, E_phi", 2: "E_rhc, E_lhc", 3: "E_co, E_cx", 4: "E_maj, E_min"}
#: Cut ICUT values.
POLAR_CUT, CONICAL_CUT = 1, 2

_FORTRAN_EXP = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+))([+-]\d+)$")


# ============================================================================ tokenizer


def fortran_float(tok: str) -> float:
    """A real number as Fortran writes it.

    Parameters
    ----------
    tok : str
        One token: a Python float literal, a ``D`` exponent (``1.5D+03``) or an exponent
        without its letter (``0.15+004``).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If ``tok`` is none of these.
    """
    try:
        return float(tok)
    except ValueError:
        pass
    t = tok.replace("D", "E").replace("d", "E")
    m = _FORTRAN_EXP.match(t)
    if m:
        return float(f"{m.group(1)}E{m.group(2)}")
    return float(t)


class _Lines:
    """Line cursor over a file's lines; its errors name the file and the line."""

    def __init__(self, path: Path, lines: list[str], error_cls: type[GraspFileError]):
        self.path, self.lines, self.pos, self.error_cls = path, lines, 0, error_cls

    @classmethod
    def open(cls, path: Path, error_cls: type[GraspFileError], kind: str) -> _Lines:
        try:
            text = path.read_text(encoding="ascii", errors="replace")
        except OSError as exc:
            raise error_cls(f"cannot read {kind} {path}: {exc.strerror or exc}") from None
        return cls(path, text.splitlines(), error_cls)

    def error(self, msg: str, lineno: int | None = None) -> GraspFileError:
        n = self.pos if lineno is None else lineno
        return self.error_cls(f"{self.path}: line {n}: {msg}")

    def more(self) -> bool:
        """Whether a non-blank line is left."""
        return any(line.strip() for line in self.lines[self.pos :])

    def raw(self) -> str:
        """The next line as it is (blank or not)."""
        line = self.lines[self.pos]
        self.pos += 1
        return line

    def next(self, what: str) -> str:
        """The next non-blank line."""
        while self.pos < len(self.lines):
            line = self.lines[self.pos]
            self.pos += 1
            if line.strip():
                return line
        raise self.error_cls(f"{self.path}: line {self.pos + 1}: file ends before {what}")

    def _values(self, line: str, what: str) -> list[float]:
        vals = []
        for tok in line.split():
            try:
                vals.append(fortran_float(tok))
            except ValueError:
                raise self.error(
                    f"non-numeric {what}: {tok!r} is not a number ({line.strip()!r})"
                ) from None
        if not all(math.isfinite(v) for v in vals):
            raise self.error(f"non-finite {what}: {line.strip()!r}")
        return vals

    def numbers(self, what: str, count: int) -> list[float]:
        """The next non-blank line as exactly ``count`` finite reals."""
        line = self.next(what)
        toks = line.split()
        if len(toks) != count:
            raise self.error(f"expected {count} values for {what}, found {len(toks)}: {line!r}")
        return self._values(line, what)

    def as_ints(self, vals: list[float], names, columns=None) -> list[int]:
        """Columns of ``vals`` (just read by `numbers`) as integers.

        ``names`` names each column taken (default: all of them) in the error raised for
        the first that is not integral.
        """
        toks = self.lines[self.pos - 1].split()
        columns = range(len(vals)) if columns is None else columns
        out = []
        for col, name in zip(columns, names, strict=True):
            if vals[col] != int(vals[col]):
                raise self.error(f"{name}={toks[col]!r} must be an integer")
            out.append(int(vals[col]))
        return out

    def integers(self, what: str, count: int) -> list[int]:
        """The next non-blank line as exactly ``count`` integers, named by ``what``'s words."""
        names = what.split()
        return self.as_ints(self.numbers(what, count), (names + [what] * count)[:count])

    def rows(self, n: int, ncomp: int, label) -> np.ndarray:
        """``n`` lines of ``2 ncomp`` reals: a fast path, else line by line with errors.

        ``label(k)`` names row ``k`` (0-based) in the messages.
        """
        width = 2 * ncomp
        block = self.lines[self.pos : self.pos + n]
        if len(block) == n and all(len(line.split()) == width for line in block):
            try:
                vals = np.array(" ".join(block).split(), dtype=np.float64).reshape(n, width)
            except ValueError:
                vals = None
            if vals is not None and np.all(np.isfinite(vals)):
                self.pos += n
                return vals
        out = np.empty((n, width))
        for k in range(n):
            what = label(k)
            line = self.next(what)
            found = len(line.split())
            if found != width:
                raise self.error(
                    f"expected {width} values (Re, Im of {ncomp} field components) for {what}, "
                    f"found {found}: {line.strip()!r}"
                )
            out[k] = self._values(line, what)
        return out


# ============================================================================ grids


@dataclass(frozen=True, eq=False)
class GraspGridSet:
    """One field set (beam) of a GRASP grid.

    Attributes
    ----------
    ix, iy : int
        Centre offset of the set in units of the grid spacing (IX, IY).
    xs, ys, xe, ye : float
        Grid limits (XS, YS, XE, YE).
    field : ndarray, complex, shape (NX, NY, NCOMP)
        ``field[i, j, c]`` is component ``c`` at ``(x[i], y[j])``. Points outside the
        row limits of a KLIMIT = 1 file are 0.
    row_limits : ndarray of int, shape (NY, 2), or None
        ``(IS, IN)`` per row for KLIMIT = 1 files; None for KLIMIT = 0.
    """

    ix: int
    iy: int
    xs: float
    ys: float
    xe: float
    ye: float
    field: np.ndarray
    row_limits: np.ndarray | None = None

    def __post_init__(self):
        field = np.asarray(self.field, dtype=np.complex128)
        if field.ndim != 3 or field.shape[2] not in (2, 3):
            raise GraspGridError(
                f"GRASP set field must have shape (NX, NY, 2|3), got {field.shape}"
            )
        if not np.all(np.isfinite(field)):
            raise GraspGridError("GRASP set field has non-finite values")
        object.__setattr__(self, "field", field)
        if self.row_limits is not None:
            lim = np.asarray(self.row_limits, dtype=np.int64)
            if lim.shape != (field.shape[1], 2):
                raise GraspGridError(f"row_limits must have shape (NY, 2), got {lim.shape}")
            object.__setattr__(self, "row_limits", lim)

    @property
    def nx(self) -> int:
        """Number of columns (NX)."""
        return self.field.shape[0]

    @property
    def ny(self) -> int:
        """Number of rows (NY)."""
        return self.field.shape[1]

    @property
    def klimit(self) -> int:
        """0 for full rows, 1 for rows with limits."""
        return 0 if self.row_limits is None else 1

    @property
    def dx(self) -> float:
        """Grid spacing along X (0 for a single column)."""
        return (self.xe - self.xs) / (self.nx - 1) if self.nx > 1 else 0.0

    @property
    def dy(self) -> float:
        """Grid spacing along Y (0 for a single row)."""
        return (self.ye - self.ys) / (self.ny - 1) if self.ny > 1 else 0.0

    @property
    def x(self) -> np.ndarray:
        """Grid values of X, ``DX*IX + XS + DX*(i-1)``."""
        return self.dx * self.ix + self.xs + self.dx * np.arange(self.nx)

    @property
    def y(self) -> np.ndarray:
        """Grid values of Y, ``DY*IY + YS + DY*(j-1)``."""
        return self.dy * self.iy + self.ys + self.dy * np.arange(self.ny)


@dataclass(frozen=True, eq=False)
class GraspGrid:
    """Contents of a GRASP ``.grd`` file.

    Attributes
    ----------
    header : tuple of str
        The text lines before ``++++`` (without line ends).
    icomp, igrid : int
        Field-component type and grid type (see `IGRID_NAMES`).
    sets : tuple of GraspGridSet
        The NSET field sets; all have the same NCOMP.
    ktype : int
        File format type; GRASP writes 1.
    """

    header: tuple[str, ...]
    icomp: int
    igrid: int
    sets: tuple[GraspGridSet, ...]
    ktype: int = 1

    def __post_init__(self):
        object.__setattr__(self, "header", tuple(str(h) for h in self.header))
        object.__setattr__(self, "sets", tuple(self.sets))
        if not self.sets:
            raise GraspGridError("a GRASP grid needs at least one field set")
        ncomps = {s.field.shape[2] for s in self.sets}
        if len(ncomps) != 1:
            raise GraspGridError(f"all sets must have the same NCOMP, got {sorted(ncomps)}")
        for line in self.header:
            if line.startswith("++++") or "\n" in line:
                raise GraspGridError(f"header line {line!r} would end or break the header")

    @property
    def ncomp(self) -> int:
        """Number of field components (2 or 3)."""
        return self.sets[0].field.shape[2]

    @property
    def nset(self) -> int:
        """Number of field sets."""
        return len(self.sets)

    @property
    def frequencies_ghz(self) -> tuple[float, ...]:
        """Frequencies from a TICRA Tools ``FREQUENCIES [GHz]:`` header block, if any."""
        out: list[float] = []
        for k, line in enumerate(self.header):
            m = re.match(r"\s*FREQUENCIES\s*\[\s*(\w+)\s*\]", line, re.IGNORECASE)
            if not m:
                continue
            scale = {"hz": 1e-9, "khz": 1e-6, "mhz": 1e-3, "ghz": 1.0, "thz": 1e3}.get(
                m.group(1).lower()
            )
            if scale is None:
                return ()
            for nxt in self.header[k + 1 :]:
                try:
                    out.extend(float(t) * scale for t in nxt.split())
                except ValueError:
                    break
        return tuple(out)

    def power(self, set_index: int = 0, component: str = "total") -> np.ndarray:
        """Power pattern of one set, shape (NX, NY), in the file's units.

        Parameters
        ----------
        set_index : int
            Which field set.
        component : {"total", "first", "second"}
            ``"total"`` is |F1|^2 + |F2|^2 (+ |F3|^2): the total power for the orthogonal
            component pairs ICOMP = 1-4, |F1|^2 for ICOMP = 9 (F1 = |E|). ``"first"`` and
            ``"second"`` give one component (e.g. co- and cross-polar for ICOMP = 3).

        Returns
        -------
        ndarray
            The power, shape (NX, NY).
        """
        if not 0 <= set_index < self.nset:
            raise GraspGridError(f"set_index {set_index} out of range: file has {self.nset} sets")
        f = self.sets[set_index].field
        if component == "first":
            return np.abs(f[..., 0]) ** 2
        if component == "second":
            return np.abs(f[..., 1]) ** 2
        if component != "total":
            raise GraspGridError(f"component must be total, first or second, got {component!r}")
        if self.icomp == 9:
            return np.abs(f[..., 0]) ** 2
        if self.icomp not in ORTHOGONAL_ICOMP:
            raise GraspGridError(
                f"ICOMP = {self.icomp} (polarisation ratios) has no total power; "
                "use component='first' or a file with ICOMP 1-4 or 9"
            )
        return np.sum(np.abs(f) ** 2, axis=-1)


def read_grasp_grid(path: str | os.PathLike) -> GraspGrid:
    """Read a GRASP grid file (KTYPE = 1, any IGRID, KLIMIT 0 or 1).

    Parameters
    ----------
    path : path-like
        The ``.grd`` file.

    Returns
    -------
    GraspGrid
        The file's header and field sets.

    Raises
    ------
    GraspGridError
        If the file is missing, has no ``++++`` line, wrong counts, non-numeric values,
        truncated or surplus rows; the message names the file and line.
    """
    path = Path(path)
    cur = _Lines.open(path, GraspGridError, "GRASP grid")
    header: list[str] = []
    for k, line in enumerate(cur.lines):
        if line.startswith("++++"):
            cur.pos = k + 1
            break
        header.append(line)
    else:
        raise GraspGridError(f"{path}: no '++++' line ending the header: not a GRASP grid file")

    (ktype,) = cur.integers("KTYPE", 1)
    if ktype != 1:
        raise cur.error(f"KTYPE = {ktype} is not supported (GRASP grid files have KTYPE = 1)")
    nset, icomp, ncomp, igrid = cur.integers("NSET ICOMP NCOMP IGRID", 4)
    if nset < 1:
        raise cur.error(f"NSET = {nset} must be >= 1")
    if ncomp not in (2, 3):
        raise cur.error(f"NCOMP = {ncomp} must be 2 or 3")
    centres = [cur.integers(f"IX IY of set {s + 1}", 2) for s in range(nset)]

    sets = []
    for s in range(nset):
        xs, ys, xe, ye = cur.numbers(f"XS YS XE YE of set {s + 1}", 4)
        nx, ny, klimit = cur.integers(f"NX NY KLIMIT of set {s + 1}", 3)
        if nx < 1 or ny < 1:
            raise cur.error(f"NX = {nx}, NY = {ny} must be >= 1")
        if klimit not in (0, 1):
            raise cur.error(f"KLIMIT = {klimit} must be 0 or 1")
        field = np.zeros((nx, ny, ncomp), dtype=np.complex128)
        limits = np.zeros((ny, 2), dtype=np.int64) if klimit == 1 else None
        if klimit == 0:
            vals = cur.rows(
                nx * ny,
                ncomp,
                lambda k, s=s, nx=nx: (
                    f"field of point ({k % nx + 1}, {k // nx + 1}) of set {s + 1}"
                ),
            )
            vals = vals.reshape(ny, nx, 2 * ncomp).transpose(1, 0, 2)
            field[:] = vals[..., 0::2] + 1j * vals[..., 1::2]
        for j in range(ny if klimit == 1 else 0):
            i_s, i_n = cur.integers(f"IS IN of row {j + 1} of set {s + 1}", 2)
            if i_n < 0 or (i_n > 0 and (i_s < 1 or i_s + i_n - 1 > nx)):
                raise cur.error(f"row limits IS = {i_s}, IN = {i_n} outside 1..NX = {nx}")
            limits[j] = (i_s, i_n)
            if i_n:
                vals = cur.rows(
                    i_n,
                    ncomp,
                    lambda k, j=j, i_s=i_s, s=s: (
                        f"field of point ({i_s + k}, {j + 1}) of set {s + 1}"
                    ),
                )
                field[i_s - 1 : i_s - 1 + i_n, j, :] = vals[:, 0::2] + 1j * vals[:, 1::2]
        cx, cy = centres[s]
        sets.append(GraspGridSet(cx, cy, xs, ys, xe, ye, field, limits))

    rest = [k for k in range(cur.pos, len(cur.lines)) if cur.lines[k].strip()]
    if rest:
        raise GraspGridError(
            f"{path}: line {rest[0] + 1}: unexpected data after the last set "
            f"(NX, NY or NSET too small?)"
        )
    return GraspGrid(tuple(header), icomp, igrid, tuple(sets), ktype)


def _fmt(x: float) -> str:
    return f"{x: .10E}"


def write_grasp_grid(path: str | os.PathLike, grid: GraspGrid, *, force: bool = True) -> Path:
    """Write ``grid`` as a GRASP grid file, atomically.

    Reals are written as ``%.10E`` (11 significant digits), so reading the file back
    reproduces every value to better than 1e-10 relative.

    Parameters
    ----------
    path : path-like
        Output file.
    grid : GraspGrid
        What to write.
    force : bool
        Overwrite an existing file (else `OutputExistsError`).

    Returns
    -------
    Path
        The file written.
    """
    out = [*grid.header, "++++", f"{grid.ktype:d}"]
    out.append(f"{grid.nset:d} {grid.icomp:d} {grid.ncomp:d} {grid.igrid:d}")
    out.extend(f"{s.ix:d} {s.iy:d}" for s in grid.sets)
    for s in grid.sets:
        out.append(" ".join(_fmt(v) for v in (s.xs, s.ys, s.xe, s.ye)))
        out.append(f"{s.nx:d} {s.ny:d} {s.klimit:d}")
        for j in range(s.ny):
            if s.row_limits is not None:
                i_s, i_n = (int(v) for v in s.row_limits[j])
                out.append(f"{i_s:d} {i_n:d}")
            else:
                i_s, i_n = 1, s.nx
            for i in range(i_s - 1, i_s - 1 + i_n):
                f = s.field[i, j]
                out.append(" ".join(_fmt(v) for c in f for v in (c.real, c.imag)))
    text = "\n".join(out) + "\n"
    return write_atomic(path, lambda p: p.write_text(text, encoding="ascii"), force=force)


def grid_to_uv(igrid: int, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Direction cosines (u, v) of GRASP grid coordinates (X, Y).

    Parameters
    ----------
    igrid : int
        1 (uv), 4 (elevation over azimuth), 5 (elevation and azimuth),
        6 (azimuth over elevation) or 7 (theta-phi).
    x, y : array_like
        Grid coordinates: u, v for IGRID = 1, otherwise angles in degrees
        (Az, El for 4-6; phi, theta for 7).

    Returns
    -------
    u, v : ndarray
        The direction cosines.

    Notes
    -----
    GRASP conventions: El over Az ``u = -sin Az cos El, v = sin El``; Az over El
    ``u = -sin Az, v = cos Az sin El``; Az and El ``Az = -theta cos phi,
    El = theta sin phi``; theta-phi ``u = sin theta cos phi, v = sin theta sin phi``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if igrid == 1:
        return x.copy(), y.copy()
    a, b = np.deg2rad(x), np.deg2rad(y)
    if igrid == 4:
        return -np.sin(a) * np.cos(b), np.sin(b)
    if igrid == 6:
        return -np.sin(a), np.cos(a) * np.sin(b)
    if igrid == 5:
        theta = np.hypot(a, b)
        sinc = np.where(theta > 0, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0)
        return -a * sinc, b * sinc
    if igrid == 7:
        return np.sin(b) * np.cos(a), np.sin(b) * np.sin(a)
    raise GraspGridError(f"IGRID = {igrid} not supported; supported: {sorted(IGRID_NAMES)}")


def uv_to_grid(igrid: int, u, v) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `grid_to_uv` on the forward hemisphere (w = sqrt(1-u^2-v^2) > 0).

    Parameters
    ----------
    igrid : int
        The grid type (see `grid_to_uv`).
    u, v : array_like
        Direction cosines.

    Returns
    -------
    x, y : ndarray
        Grid coordinates; for IGRID = 7 phi in [0, 360) deg and theta in [0, 90] deg.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if igrid == 1:
        return u.copy(), v.copy()
    s2 = u * u + v * v
    if np.any(s2 > 1.0):
        raise GraspGridError("direction cosines with u^2 + v^2 > 1 have no grid coordinates")
    w = np.sqrt(1.0 - s2)
    if igrid == 4:
        return np.rad2deg(np.arctan2(-u, w)), np.rad2deg(np.arcsin(v))
    if igrid == 6:
        return np.rad2deg(np.arcsin(-u)), np.rad2deg(np.arctan2(v, w))
    if igrid == 5:
        s = np.sqrt(s2)
        theta = np.arcsin(np.minimum(s, 1.0))
        fac = np.where(s > 0, theta / np.where(s > 0, s, 1.0), 1.0)
        return np.rad2deg(-u * fac), np.rad2deg(v * fac)
    if igrid == 7:
        phi = np.mod(np.rad2deg(np.arctan2(v, u)), 360.0)
        return phi, np.rad2deg(np.arcsin(np.minimum(np.sqrt(s2), 1.0)))
    raise GraspGridError(f"IGRID = {igrid} not supported; supported: {sorted(IGRID_NAMES)}")


# ============================================================================ cuts


@dataclass(frozen=True)
class GraspCut:
    """One cut of a GRASP cut file: its header values and complex field components.

    Attributes
    ----------
    text : str
        The cut's text line.
    v_ini_deg, v_inc_deg : float
        First value and step of the swept variable.
    v_num : int
        Number of points.
    c_deg : float
        The constant of the cut.
    icomp, icut, ncomp : int
        Component type, cut type (1 polar, 2 conical) and number of components.
    fields : ndarray, complex, shape (V_NUM, NCOMP)
        The field components.
    line : int
        Line number of the cut's header in its file (0 if not read from one).
    """

    text: str
    v_ini_deg: float
    v_inc_deg: float
    v_num: int
    c_deg: float
    icomp: int
    icut: int
    ncomp: int
    fields: np.ndarray
    line: int = 0

    @property
    def positions_deg(self) -> np.ndarray:
        """Values of the swept variable (deg)."""
        return self.v_ini_deg + self.v_inc_deg * np.arange(self.v_num)

    def power(self) -> np.ndarray:
        """Power |E|^2: |E1|^2 + |E2|^2 for ICOMP 1-4, |E1|^2 for ICOMP 9.

        Returns
        -------
        ndarray
            The power at each point, shape (V_NUM,).

        Raises
        ------
        CutFileError
            For ICOMP 5-8, which hold cross-polar ratios, not fields.
        """
        if self.icomp in ORTHOGONAL_ICOMP:
            return np.sum(np.abs(self.fields[:, :2]) ** 2, axis=1)
        if self.icomp == 9:
            return np.abs(self.fields[:, 0]) ** 2
        raise CutFileError(
            f"cut at line {self.line}: ICOMP={self.icomp} holds cross-polar ratios, not fields;"
            " no power pattern can be formed (export ICOMP 1-4)"
        )


_CUT_HEADER = "V_INI V_INC V_NUM C ICOMP ICUT NCOMP"


def read_cut_file(path: str | os.PathLike) -> list[GraspCut]:
    """Read every cut of a GRASP cut file.

    Parameters
    ----------
    path : path-like
        The ``.cut`` file.

    Returns
    -------
    list of GraspCut
        The cuts in file order.

    Raises
    ------
    CutFileError
        If the file is missing, empty, or malformed; the message names the file and line.
    """
    path = Path(path)
    cur = _Lines.open(path, CutFileError, "GRASP cut file")
    cuts: list[GraspCut] = []
    while cur.more():
        text = cur.raw().rstrip()
        vals = cur.numbers(f"{_CUT_HEADER} of the cut {text!r}", 7)
        hl = cur.pos
        v_ini, v_inc, c = vals[0], vals[1], vals[3]
        v_num, icomp, icut, ncomp = cur.as_ints(
            vals, ("V_NUM", "ICOMP", "ICUT", "NCOMP"), (2, 4, 5, 6)
        )
        if v_num < 1:
            raise cur.error(f"V_NUM={v_num} must be >= 1", hl)
        if not 1 <= icomp <= 9:
            raise cur.error(f"ICOMP={icomp} must be 1..9", hl)
        if icut not in (POLAR_CUT, CONICAL_CUT):
            raise cur.error(f"ICUT={icut} must be 1 (polar) or 2 (conical)", hl)
        if ncomp not in (2, 3):
            raise cur.error(f"NCOMP={ncomp} must be 2 or 3", hl)
        data = cur.rows(v_num, ncomp, lambda k, hl=hl: f"row {k + 1} of the cut at line {hl}")
        fields = data[:, 0::2] + 1j * data[:, 1::2]
        cuts.append(GraspCut(text, v_ini, v_inc, v_num, c, icomp, icut, ncomp, fields, hl))
    if not cuts:
        raise CutFileError(f"{path}: no cuts found (empty file)")
    return cuts


def format_cuts(cuts) -> str:
    """The text of a GRASP cut file holding ``cuts``.

    Parameters
    ----------
    cuts : iterable of GraspCut
        The cuts, in file order.

    Returns
    -------
    str
        The file's text, in the layout `read_cut_file` reads (reals as ``%.10E``).
    """
    out = []
    for cut in cuts:
        out.append(cut.text)
        out.append(
            f" {cut.v_ini_deg: .10E} {cut.v_inc_deg: .10E} {cut.v_num:5d} {cut.c_deg: .10E}"
            f" {cut.icomp:4d} {cut.icut:4d} {cut.ncomp:4d}"
        )
        f = np.asarray(cut.fields, dtype=complex).reshape(cut.v_num, cut.ncomp)
        for row in f:
            out.append("".join(f" {v.real: .10E} {v.imag: .10E}" for v in row))
    return "\n".join(out) + "\n"


def write_cut_file(path: str | os.PathLike, cuts, *, force: bool = True) -> Path:
    """Write ``cuts`` as a GRASP cut file, atomically.

    Parameters
    ----------
    path : path-like
        Output file.
    cuts : iterable of GraspCut
        What to write.
    force : bool
        Overwrite an existing file (else `OutputExistsError`).

    Returns
    -------
    Path
        The file written.
    """
    return write_text_atomic(path, format_cuts(cuts), force=force)
