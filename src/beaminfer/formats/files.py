"""Atomic file output: write to a temporary file in the target folder, then rename.

Every product of beaminfer goes through these helpers so that an interrupted
run never leaves a half-written file behind. A temporary file is named
``.<name>.<random>.<pid>.part``, ``<pid>`` the writing process: a temporary whose
writer is gone (a SIGKILL) is stale, and :func:`remove_stale_temporaries` removes
it; one whose writer is alive is never touched.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from beaminfer.errors import OutputExistsError
from beaminfer.runtime import stage


def refuse_existing(paths, force: bool = False) -> None:
    """Raise OutputExistsError for the first of ``paths`` that exists, unless ``force``.

    Called before the work starts, so that an existing output fails fast, not after it."""
    if force:
        return
    for p in map(Path, paths):
        if p.exists():
            raise OutputExistsError(f"output exists: {p} (use --force to overwrite)")


#: The suffix of every temporary file.
PART_SUFFIX = ".part"

#: This process's temporaries not yet renamed or removed (a signal handler that ends the
#: process without unwinding removes them: :func:`remove_own_temporaries`).
_LIVE: set = set()
#: How deep this process is inside renames that must not be cut (:func:`critical_depth`).
_CRITICAL = [0]


def critical_depth() -> int:
    """Nonzero while a group of renames is under way (a watcher must wait for it)."""
    return _CRITICAL[0]


def remove_own_temporaries() -> list[Path]:
    """Remove every temporary this process made and has not renamed; returns them."""
    removed = []
    for tmp in list(_LIVE):
        _LIVE.discard(tmp)
        with contextlib.suppress(OSError):
            tmp.unlink()
            removed.append(tmp)
    return removed


def _temporary(path: Path) -> Path:
    """A new empty temporary file next to ``path``, named after it and this process."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=f".{os.getpid()}{PART_SUFFIX}", dir=path.parent
    )
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; outputs get the usual mode
    _LIVE.add(Path(tmp))
    stage("writing")
    return Path(tmp)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, force: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    On any exception (KeyboardInterrupt included) the temporary file is removed
    and ``path`` is left untouched.
    """
    path = Path(path)
    refuse_existing([path], force)
    tmp_path = _temporary(path)
    try:
        yield tmp_path
        _CRITICAL[0] += 1
        try:
            os.replace(tmp_path, path)
            _LIVE.discard(tmp_path)
        finally:
            _CRITICAL[0] -= 1
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        _LIVE.discard(tmp_path)
        raise


@contextlib.contextmanager
def atomic_group(
    paths: Iterable[str | os.PathLike],
    *,
    force: bool = True,
    check: Callable[[], None] | None = None,
) -> Iterator[list[Path]]:
    """All-or-nothing output of several files: yield one temporary path per file.

    On success every temporary is renamed onto its file; on any exception (an
    interrupt included) every temporary is removed and no file is touched.

    Parameters
    ----------
    paths : iterable of path-like
        The files to write.
    force : bool
        Overwrite existing files (otherwise OutputExistsError before anything).
    check : callable, optional
        Called just before the renames (e.g. an interrupt latch's ``check``); an
        exception it raises aborts the group.

    Yields
    ------
    list of Path
        The temporaries, in the order of ``paths``.

    Notes
    -----
    During the renames (a few milliseconds) SIGINT is deferred: it is raised as
    KeyboardInterrupt once every file is in place, so that a group is never left
    half renamed.
    """
    paths = [Path(p) for p in paths]
    refuse_existing(paths, force)
    tmps: list[Path] = []
    try:
        for p in paths:
            tmps.append(_temporary(p))
        yield tmps
        with _sigint_deferred() as deferred:
            if check is not None:
                check()
            if deferred:
                raise KeyboardInterrupt
            for tmp, p in zip(tmps, paths, strict=True):
                os.replace(tmp, p)
                _LIVE.discard(tmp)
    except BaseException:
        for tmp in tmps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            _LIVE.discard(tmp)
        raise


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[list]:
    """Hold SIGINT and SIGTERM back inside the block; raise KeyboardInterrupt after it if
    one came.

    The yielded list is non-empty once a signal arrived. Only the main thread can
    handle signals; elsewhere only :func:`critical_depth` tells a watcher to wait.
    """
    hits: list = []
    _CRITICAL[0] += 1
    if threading.current_thread() is not threading.main_thread():
        try:
            yield hits
        finally:
            _CRITICAL[0] -= 1
        return
    previous = {
        s: signal.signal(s, lambda signum, frame: hits.append(signum))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield hits
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _CRITICAL[0] -= 1
    if hits:
        with contextlib.suppress(Exception):
            handler = previous[hits[0]]
            if callable(handler):  # the command's handler learns which signal it was
                handler(hits[0], None)
        raise KeyboardInterrupt


def writer_pid(part: str | os.PathLike) -> int | None:
    """The PID a temporary file's name records, None for another name.

    Parameters
    ----------
    part : path-like
        A file named ``.<name>.<random>.<pid>.part`` (or ``.<name>.<pid>.part``).

    Returns
    -------
    int or None
        ``<pid>``, or None when the name holds none (a temporary of an older version).
    """
    name = Path(part).name
    if not (name.startswith(".") and name.endswith(PART_SUFFIX)):
        return None
    stem = name[: -len(PART_SUFFIX)]
    tail = stem.rsplit(".", 1)[-1]
    return int(tail) if tail.isdigit() and stem.count(".") >= 2 else None


def process_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user counts as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # pragma: no cover - e.g. an out-of-range PID
        return False
    return True


def remove_stale_temporaries(folder, *, unnamed: bool = False) -> list[Path]:
    """Remove the temporary files of writers that are gone (killed) from ``folder``.

    Parameters
    ----------
    folder : path-like
        An output folder (nothing happens when it does not exist).
    unnamed : bool
        Also remove temporaries whose name records no PID (written by an older
        version); only a caller that holds the folder, as a locked run directory,
        may ask for it.

    Returns
    -------
    list of Path
        The files removed. A temporary of a live process (this one included) is
        never removed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for part in sorted(folder.glob(f".*{PART_SUFFIX}")):
        pid = writer_pid(part)
        stale = unnamed if pid is None else pid != os.getpid() and not process_alive(pid)
        if stale and part.is_file():
            with contextlib.suppress(FileNotFoundError):
                part.unlink()
                removed.append(part)
    return removed


def write_atomic(path: str | os.PathLike, writer: Callable[[Path], None], *, force=True) -> Path:
    """Call ``writer(tmp_path)`` and move the result onto ``path`` atomically."""
    with atomic_path(path, force=force) as tmp:
        writer(tmp)
    return Path(path)


def write_text_atomic(path, text: str, *, force: bool = True) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return write_atomic(path, lambda p: p.write_text(text), force=force)


def write_json_atomic(path, obj, *, force: bool = True) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n", force=force)


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
