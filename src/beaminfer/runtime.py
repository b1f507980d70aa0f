"""Process-wide settings, switched on by the command entry point and the test suite.

Nothing in the package changes global state on import. :func:`configure` is the one
place that does: JAX in float64 (positions to 1e-6 rad matter), JAX's persistent
compilation cache in the user's cache folder, and matplotlib's non-interactive Agg
backend. A script that calls the library directly calls :func:`configure` first (or
just :func:`enable_float64`).
"""

from __future__ import annotations

import hashlib
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_limits


def enable_float64() -> None:
    """Switch JAX to 64-bit floats (idempotent)."""
    import jax

    jax.config.update("jax_enable_x64", True)


def single_threaded_blas():
    """A context in which BLAS and LAPACK run on one thread (threadpoolctl).

    For loops of many small factorisations (a few hundred rows each: the noise blocks
    of rings and crossings). A multi-threaded OpenBLAS spends more time handing such
    small matrices between its threads than computing, and far more on a loaded
    machine: 200 blocks of 170 rows took 3.2 s wall with OpenBLAS's 2 threads and
    0.07 s on one (2 cores, load 5; side by side: ``benchmarks/bench_small_blas.py``).

    Returns
    -------
    contextlib.AbstractContextManager
        ``threadpoolctl.threadpool_limits(1, "blas")``; the previous limits come back
        on exit.
    """
    return threadpool_limits(limits=1, user_api="blas")


def use_agg_backend() -> None:
    """Select matplotlib's file-only Agg backend, so no figure needs a display."""
    import matplotlib

    matplotlib.use("Agg")


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/beaminfer`` (default ``~/.cache/beaminfer``); safe to delete."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "beaminfer"


def host_tag(cpuinfo: str | None = None) -> str:
    """The kind of machine a compiled program was built for: ``<arch>-<12 hex digits>``.

    XLA compiles CPU programs for the host's instruction set, and JAX's cache key
    does not name it (platform "cpu", the jaxlib version, the device topology). A
    home folder shared by nodes of different CPUs (a cluster's network file system)
    would then hand one node another's code: at best rejected by XLA's loader with an
    error line per entry and compiled again (then written back, for the other kind to
    reject in turn), at worst run with instructions the CPU lacks. The tag hashes the
    architecture, the CPU model and its feature flags (``/proc/cpuinfo`` on Linux,
    else :func:`platform.processor`), so each kind of machine keeps its own entries.

    Parameters
    ----------
    cpuinfo : str, optional
        The text of ``/proc/cpuinfo`` (read when None; absent off Linux).

    Returns
    -------
    str
        E.g. ``x86_64-3f2a9c1b7e0d``.
    """
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(errors="replace")
        except OSError:
            cpuinfo = ""
    keys = ("model name", "flags", "features", "cpu part", "cpu implementer", "hardware")
    first = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        key = key.strip().lower()
        if sep and key in keys and key not in first:
            value = value.strip()
            flags = key in ("flags", "features")
            first[key] = " ".join(sorted(value.split())) if flags else value
    described = "\n".join(f"{k}={first[k]}" for k in sorted(first)) or platform.processor()
    digest = hashlib.sha256(f"{platform.machine()}\n{described}".encode()).hexdigest()[:12]
    return f"{platform.machine() or 'unknown'}-{digest}"


def compile_cache_folder(root: Path | None = None) -> Path:
    """The folder of this machine's JAX compilation cache: ``root/jax/<host_tag()>``.

    Parameters
    ----------
    root : pathlib.Path, optional
        Cache folder; :func:`cache_root` by default.

    Returns
    -------
    pathlib.Path
        The folder (not created).
    """
    root = cache_root() if root is None else Path(root)
    return root / "jax" / host_tag()


#: Cache folders this process has checked, and the answer (the root or None).
_CHECKED: dict = {}


def enable_compile_cache(root: Path | None = None) -> Path | None:
    """JAX's persistent compilation cache in :func:`compile_cache_folder`, checked first.

    The folder is this kind of machine's own (:func:`host_tag`). A cache folder that
    cannot be written switches the cache off, and entries that cannot be read
    (truncated or damaged files) are deleted, each with one line on stderr, instead of
    JAX warning about every entry on every run. The check runs once per folder and
    process.

    Parameters
    ----------
    root : pathlib.Path, optional
        Cache folder; :func:`cache_root` by default.

    Returns
    -------
    pathlib.Path or None
        ``root``, or None where the folder cannot be made or written (a read-only
        home): the run then compiles every time, which is slower but correct.
    """
    import jax

    root = cache_root() if root is None else Path(root)
    if root in _CHECKED:
        return _CHECKED[root]
    folder = compile_cache_folder(root)
    usable = _writable(folder)
    if not usable:
        _say(f"the compile cache {folder} cannot be written; compiling without it (slower)")
    else:
        bad = _remove_unreadable_entries(folder)
        if bad:
            what = "entry" if bad == 1 else "entries"
            _say(f"removed {bad} unreadable {what} from the compile cache {folder}")
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    _CHECKED[root] = root if usable else None
    return _CHECKED[root]


#: The environment variable that makes :func:`stage` print markers (tests wait on them).
STAGE_ENV = "BEAMINFER_STAGE_MARKERS"


def stage(name: str) -> None:
    """Print ``beaminfer-stage: <name>`` on stderr when :data:`STAGE_ENV` is set.

    The markers tell a test that sends a signal at a stage (imports, tracing, sampling,
    writing) when the stage is reached, whatever the machine's speed.
    """
    if os.environ.get(STAGE_ENV):
        try:
            print(f"beaminfer-stage: {name}", file=sys.stderr, flush=True)
        except (OSError, ValueError):  # pragma: no cover - stderr closed
            pass


def _say(text: str) -> None:
    print(f"beaminfer: {text}", file=sys.stderr, flush=True)


def _writable(folder: Path) -> bool:
    """Whether ``folder`` can be made and a file written into it (tried, not guessed)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
        for entry in folder.iterdir():  # JAX rewrites entries' access times
            if not os.access(entry, os.R_OK | os.W_OK):
                return False
    except OSError:
        return False
    return True


#: Marks the last check of a cache folder: only entries written since are read again.
CHECKED_STAMP = ".beaminfer-checked"


def _remove_unreadable_entries(folder: Path) -> int:
    """Delete the cache entries that do not decompress (JAX would warn on each); a count.

    Only entries written (or changed) since the folder's last check are read: an entry
    is damaged when its write was cut short, so this costs little on every run.
    """
    from jax._src.compilation_cache import decompress_executable

    stamp = folder / CHECKED_STAMP
    started = time.time()
    since = stamp.stat().st_mtime - 2.0 if stamp.exists() else -1.0
    bad = 0
    for entry in folder.glob("*-cache"):
        try:
            if entry.stat().st_mtime < since:
                continue
            data = entry.read_bytes()
            if len(data) < 8:
                raise ValueError("too short")
            decompress_executable(data)
        except FileNotFoundError:  # evicted meanwhile by another process
            continue
        except Exception:  # noqa: BLE001 - any failure to read means a bad entry
            for f in (entry, entry.with_name(entry.name[: -len("-cache")] + "-atime")):
                try:
                    f.unlink()
                except FileNotFoundError:
                    pass
                except OSError:
                    return bad
            bad += 1
    try:
        stamp.touch()
        os.utime(stamp, (started, started))
    except OSError:
        pass
    return bad


def configure(*, compile_cache: bool = True) -> Path | None:
    """Float64, the Agg backend and (optionally) the compile cache; returns the cache root."""
    enable_float64()
    use_agg_backend()
    return enable_compile_cache() if compile_cache else None
