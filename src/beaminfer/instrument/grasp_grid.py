"""Read and write TICRA GRASP grid files (``.grd``), the format of the Planck beam releases.

Layout (records as GRASP writes them, one per line; see ``docs/beams.md``)::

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
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import write_atomic

__all__ = [
    "GraspGridError",
    "GraspGridSet",
    "GraspGrid",
    "IGRID_NAMES",
    "read_grasp_grid",
    "write_grasp_grid",
    "grid_to_uv",
    "uv_to_grid",
]


class GraspGridError(BeamInferError):
    """A GRASP grid file is malformed or uses an unsupported option."""


#: GRASP grid types (the IGRID record) and what the two grid variables X, Y are.
IGRID_NAMES: dict[int, str] = {
    1: "uv (X = u, Y = v direction cosines)",
    4: "elevation over azimuth (X = Az, Y = El, deg)",
    5: "elevation and azimuth (X = Az, Y = El, deg)",
    6: "azimuth over elevation (X = Az, Y = El, deg)",
    7: "theta-phi (X = phi, Y = theta, deg)",
}

#: Field-component types (the ICOMP record) whose power is |F1|^2 + |F2|^2 (+ |F3|^2).
_ORTHOGONAL_ICOMP = {1: "E_theta, E_phi", 2: "E_rhc, E_lhc", 3: "E_co, E_cx", 4: "E_maj, E_min"}

_FORTRAN_EXP = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+))([+-]\d{2,3})$")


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
        return self.field.shape[0]

    @property
    def ny(self) -> int:
        return self.field.shape[1]

    @property
    def klimit(self) -> int:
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
        return self.sets[0].field.shape[2]

    @property
    def nset(self) -> int:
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
        if self.icomp not in _ORTHOGONAL_ICOMP:
            raise GraspGridError(
                f"ICOMP = {self.icomp} (polarisation ratios) has no total power; "
                "use component='first' or a file with ICOMP 1-4 or 9"
            )
        return np.sum(np.abs(f) ** 2, axis=-1)


# ----------------------------------------------------------------------------- reading


def _to_float(tok: str) -> float:
    try:
        return float(tok)
    except ValueError:
        pass
    t = tok.replace("D", "E").replace("d", "E")
    m = _FORTRAN_EXP.match(t)  # GRASP writes 0.123456789-100 for 1.23456789E-101
    if m:
        return float(f"{m.group(1)}E{m.group(2)}")
    return float(t)


class _Lines:
    """Line cursor that reports file and line number in its errors."""

    def __init__(self, path: Path, lines: list[str]):
        self.path, self.lines, self.pos = path, lines, 0

    def error(self, msg: str, lineno: int | None = None) -> GraspGridError:
        n = self.pos if lineno is None else lineno
        return GraspGridError(f"{self.path}: line {n}: {msg}")

    def next(self, what: str) -> str:
        while self.pos < len(self.lines):
            line = self.lines[self.pos]
            self.pos += 1
            if line.strip():
                return line
        raise GraspGridError(f"{self.path}: line {self.pos + 1}: file ends before {what}")

    def numbers(self, what: str, count: int, kind=float) -> list:
        line = self.next(what)
        toks = line.split()
        if len(toks) != count:
            raise self.error(f"expected {count} values for {what}, found {len(toks)}: {line!r}")
        try:
            vals = [int(t) for t in toks] if kind is int else [_to_float(t) for t in toks]
        except ValueError:
            raise self.error(f"non-numeric {what}: {line!r}") from None
        if kind is float and not all(math.isfinite(v) for v in vals):
            raise self.error(f"non-finite {what}: {line!r}")
        return vals


def _read_rows(cur: _Lines, n: int, width: int, ncomp: int, label):
    """Read ``n`` field lines of ``width`` reals: fast path, then a line-by-line check."""
    block = cur.lines[cur.pos : cur.pos + n]
    if len(block) == n and all(block_line.strip() for block_line in block):
        try:
            vals = np.loadtxt(block, dtype=np.float64, ndmin=2)
        except ValueError:
            vals = None
        if vals is not None and vals.shape == (n, width) and np.all(np.isfinite(vals)):
            cur.pos += n
            return vals
    out = np.empty((n, width))
    for k in range(n):
        what = f"field of point {label(k)}"
        line = cur.next(what)
        toks = line.split()
        if len(toks) != width:
            raise cur.error(
                f"expected {width} values (NCOMP = {ncomp} complex) for {what}, found {len(toks)}"
            )
        try:
            out[k] = [_to_float(t) for t in toks]
        except ValueError:
            raise cur.error(f"non-numeric {what}: {line!r}") from None
        if not np.all(np.isfinite(out[k])):
            raise cur.error(f"non-finite {what}: {line!r}")
    return out


def read_grasp_grid(path: str | os.PathLike) -> GraspGrid:
    """Read a GRASP grid file (KTYPE = 1, any IGRID, KLIMIT 0 or 1).

    Parameters
    ----------
    path : path-like
        The ``.grd`` file.

    Returns
    -------
    GraspGrid

    Raises
    ------
    GraspGridError
        If the file is missing, has no ``++++`` line, wrong counts, non-numeric values,
        truncated or surplus rows; the message names the file and line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii", errors="replace")
    except OSError as exc:
        raise GraspGridError(f"cannot read GRASP grid {path}: {exc.strerror or exc}") from None
    lines = text.splitlines()
    header: list[str] = []
    for k, line in enumerate(lines):
        if line.startswith("++++"):
            cur = _Lines(path, lines)
            cur.pos = k + 1
            break
        header.append(line)
    else:
        raise GraspGridError(f"{path}: no '++++' line ending the header: not a GRASP grid file")

    (ktype,) = cur.numbers("KTYPE", 1, int)
    if ktype != 1:
        raise cur.error(f"KTYPE = {ktype} is not supported (GRASP grid files have KTYPE = 1)")
    nset, icomp, ncomp, igrid = cur.numbers("NSET ICOMP NCOMP IGRID", 4, int)
    if nset < 1:
        raise cur.error(f"NSET = {nset} must be >= 1")
    if ncomp not in (2, 3):
        raise cur.error(f"NCOMP = {ncomp} must be 2 or 3")
    centres = [cur.numbers(f"IX IY of set {s + 1}", 2, int) for s in range(nset)]

    sets = []
    width = 2 * ncomp
    for s in range(nset):
        xs, ys, xe, ye = cur.numbers(f"XS YS XE YE of set {s + 1}", 4, float)
        nx, ny, klimit = cur.numbers(f"NX NY KLIMIT of set {s + 1}", 3, int)
        if nx < 1 or ny < 1:
            raise cur.error(f"NX = {nx}, NY = {ny} must be >= 1")
        if klimit not in (0, 1):
            raise cur.error(f"KLIMIT = {klimit} must be 0 or 1")
        field = np.zeros((nx, ny, ncomp), dtype=np.complex128)
        limits = np.zeros((ny, 2), dtype=np.int64) if klimit == 1 else None
        if klimit == 0:
            vals = _read_rows(
                cur,
                nx * ny,
                width,
                ncomp,
                lambda k, s=s, nx=nx: f"({k % nx + 1}, {k // nx + 1}) of set {s + 1}",
            )
            vals = vals.reshape(ny, nx, width).transpose(1, 0, 2)
            field[:] = vals[..., 0::2] + 1j * vals[..., 1::2]
        for j in range(ny if klimit == 1 else 0):
            i_s, i_n = cur.numbers(f"IS IN of row {j + 1} of set {s + 1}", 2, int)
            if i_n < 0 or (i_n > 0 and (i_s < 1 or i_s + i_n - 1 > nx)):
                raise cur.error(f"row limits IS = {i_s}, IN = {i_n} outside 1..NX = {nx}")
            limits[j] = (i_s, i_n)
            if i_n:
                vals = _read_rows(
                    cur,
                    i_n,
                    width,
                    ncomp,
                    lambda k, j=j, i_s=i_s, s=s: f"({i_s + k}, {j + 1}) of set {s + 1}",
                )
                field[i_s - 1 : i_s - 1 + i_n, j, :] = vals[:, 0::2] + 1j * vals[:, 1::2]
        cx, cy = centres[s]
        sets.append(GraspGridSet(cx, cy, xs, ys, xe, ye, field, limits))

    rest = [k for k in range(cur.pos, len(lines)) if lines[k].strip()]
    if rest:
        raise GraspGridError(
            f"{path}: line {rest[0] + 1}: unexpected data after the last set "
            f"(NX, NY or NSET too small?)"
        )
    return GraspGrid(tuple(header), icomp, igrid, tuple(sets), ktype)


# ----------------------------------------------------------------------------- writing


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


# ----------------------------------------------------------------------------- coordinates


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

    For IGRID = 7 phi is returned in [0, 360) deg and theta in [0, 90] deg.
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
