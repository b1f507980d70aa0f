"""Names that come from data (detector names, planets, file stems) and become file names.

A name read from an input file or a focal plane is a name, not a path: :func:`safe_name`
refuses one that could leave the output folder (``../../x``, ``/etc/x``, ``a/b``) or that
a file system cannot hold (a NUL, a control character, an empty name). Non-ASCII letters
are names like any other. :func:`inside` is the last guard of a writer: the path it is
about to write must lie inside the output folder.
"""

from __future__ import annotations

import os
import unicodedata
from pathlib import Path

from beaminfer.errors import BeamInferError

#: The longest name accepted (file systems take 255 bytes; room is left for a prefix).
MAX_NAME_CHARS = 128


def safe_name(name, what: str = "a name") -> str:
    """``name`` as a string, refused if it is not a plain file-name component.

    Parameters
    ----------
    name : object
        The name (converted with ``str``).
    what : str
        What it names, for the message (``"detector name"``).

    Returns
    -------
    str
        The name, unchanged.

    Raises
    ------
    BeamInferError
        Empty, too long, ``.`` or ``..``, starting with a dot, or holding a path separator,
        a NUL or another control character.
    """
    text = str(name)
    why = None
    if not text.strip():
        why = "it is empty"
    elif len(text) > MAX_NAME_CHARS:
        why = f"it is longer than {MAX_NAME_CHARS} characters"
    elif text.startswith("."):
        why = "it starts with a dot"
    elif any(sep in text for sep in {"/", "\\", os.sep, os.altsep or "/"}):
        why = "it holds a path separator"
    elif any(unicodedata.category(c).startswith("C") for c in text):
        why = "it holds a control character"
    if why:
        raise BeamInferError(f"{what} {text!r} cannot name a file: {why} (a name, not a path)")
    return text


def inside(folder, path) -> Path:
    """``path``, refused unless it lies inside ``folder`` (both resolved).

    Raises
    ------
    BeamInferError
        ``path`` is outside ``folder``.
    """
    root = Path(folder).resolve()
    target = Path(path).resolve()
    if target != root and root not in target.parents:
        raise BeamInferError(
            f"refusing to write {path}: it lies outside the output folder {folder}"
        )
    return Path(path)


def header_text(text) -> str:
    r"""``text`` for a FITS header card, which holds printable ASCII only.

    Non-ASCII characters (a path with ``é`` or ``ü``) and control characters are written as
    Python escapes (``\xe9``, ``\u2013``), so any path or name can be recorded; the
    file's checksum in the card beside it identifies the file exactly.

    Examples
    --------
    >>> header_text("/data/Jupiter é 1.nc")
    '/data/Jupiter \\xe9 1.nc'
    """
    out = str(text).encode("ascii", "backslashreplace").decode("ascii")
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in out)
