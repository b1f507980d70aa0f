"""One command's session: the interrupt latch, runtime settings, stale temporaries, errors.

:func:`execute` is what ``beaminfer`` runs for every sub-command (``beaminfer.cli``
only collects the sub-commands' parsers).
"""

from __future__ import annotations

import contextlib
import errno
import gc
import os
import sys
from pathlib import Path

from beaminfer.errors import BeamInferError
from beaminfer.formats.files import remove_stale_temporaries, sha256_file
from beaminfer.runtime import enable_float64, stage, use_agg_backend
from beaminfer.workflow.interrupt import Interrupt, arm, exit_code, message
from beaminfer.workflow.rundir import claim_folder


def execute(build_parser, argv=None) -> int:
    """Parse ``argv`` with ``build_parser()`` and run the command it names.

    Parameters
    ----------
    build_parser : callable
        Returns the ``argparse`` parser; each sub-command sets ``func`` (and optionally
        ``out_folder``, and ``uses_jax=False`` where it never runs JAX: float64 is then
        not switched on, which would import JAX).
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: the command's, 2 for a user error.

    Notes
    -----
    A signal (SIGINT: 130, SIGTERM: 143) ends the process itself, once the atomic
    writers have removed their temporary files: stdio is flushed and the interpreter
    left with ``os._exit``, as its shutdown can crash while JAX compiles in threads
    (:mod:`beaminfer.workflow.interrupt`; the entry point installs its handlers before
    anything heavy is imported).
    """
    name = "beaminfer"
    try:
        # the latch: an interrupt a library swallows (one landing in JAX's garbage-
        # collector callback while it is imported) still ends the command with 130
        with Interrupt() as interrupt, _latched_interrupts_quiet():
            parser = build_parser()
            try:
                args = parser.parse_args(argv)
            except SystemExit as exc:  # --help (0) or a refused argument (2, one line)
                return exc.code if isinstance(exc.code, int) else 2
            if not getattr(args, "func", None):
                parser.print_help()
                return 2
            name = f"beaminfer {args.command}"
            stage("parsed")

            if getattr(args, "uses_jax", True):  # False: the command never loads JAX
                enable_float64()
            use_agg_backend()
            stage("imported")
            arm(name)
            refuse_repeated_inputs(args)
            claim, code = _claim_output(args), None
            try:
                _remove_stale_temporaries(name, args)
                interrupt.check()
                stage("command")
                code = int(args.func(args) or 0)
                interrupt.check()
            finally:
                if claim is not None:
                    claim.release(succeeded=code == 0)
            return code
    except BeamInferError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # disk full, a folder made read-only under us, ...
        _close_open_files()
        print(f"{name}: error: {_os_error_text(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _exit_interrupted(name)
    return 130  # pragma: no cover - _exit_interrupted does not return


@contextlib.contextmanager
def _latched_interrupts_quiet():
    """Do not print the KeyboardInterrupts a library swallows: the latch has them."""
    previous = sys.unraisablehook

    def hook(unraisable):
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def output_folder(args) -> Path | None:
    """The output folder of a parsed command: its ``out_folder(args)`` (None: it writes no
    folder), else ``--out``."""
    folder = getattr(args, "out_folder", None)
    if callable(folder):
        folder = folder(args)
        return None if folder is None else Path(folder)
    out = getattr(args, "out", None)
    return Path(out) if out else None


def _claim_output(args):
    """Take the command's output folder (:func:`beaminfer.workflow.rundir.claim_folder`):
    checked, locked for the command's duration, refused if it holds another run of this
    command (its ``identity``: the argument names whose values, files by checksum, make a
    run this run)."""
    folder = output_folder(args)
    if folder is None:
        return None

    identity = None
    names = getattr(args, "identity", None)
    if names:
        identity = {n: _identity_value(getattr(args, n, None)) for n in names}
    return claim_folder(folder, args.command, identity, force=bool(getattr(args, "force", False)))


def refuse_repeated_inputs(args) -> None:
    """Refuse a list argument that names the same data twice (one file, or two files with
    equal SHA-256): a transit or posterior given twice would count twice.

    Raises
    ------
    BeamInferError
        Naming both files.
    """
    for value in vars(args).values():
        if not isinstance(value, list | tuple) or len(value) < 2:
            continue
        files = [Path(v) for v in value if isinstance(v, str | Path) and Path(v).is_file()]
        seen: dict[str, Path] = {}
        for f in files:
            digest = sha256_file(f)
            if digest in seen:
                same = "the same file" if f.resolve() == seen[digest].resolve() else "the same data"
                raise BeamInferError(
                    f"{f} is {same} as {seen[digest]} (SHA-256 {digest[:12]}...): an input "
                    "given twice would count twice; give each once"
                )
            seen[digest] = f


def _identity_value(value):
    """An argument's value in an identity: a file by its SHA-256, a list item by item."""
    if isinstance(value, list | tuple):
        return [_identity_value(v) for v in value]
    if isinstance(value, str | Path) and Path(value).is_file():
        return {"sha256": sha256_file(value)}
    return value


def _os_error_text(exc: OSError) -> str:
    """One line for an OSError: what failed, on which file."""
    where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
    if exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
        return f"no space left on the device{where}; nothing half-written was kept"
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"permission denied{where}"
    text = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    return f"{text}{where}"


def _close_open_files() -> None:
    """Close every HDF5 file still open (xarray's cache, h5py), so that the interpreter's
    shutdown does not crash in the HDF5 library after a failed write."""
    with contextlib.suppress(Exception):
        if "xarray" in sys.modules:
            from xarray.backends.file_manager import FILE_CACHE

            for manager in list(FILE_CACHE.values()):
                with contextlib.suppress(Exception):
                    manager.close()
            FILE_CACHE.clear()
    with contextlib.suppress(Exception):
        if "h5py" in sys.modules:
            import h5py

            for fid in h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE):
                with contextlib.suppress(Exception):
                    fid.close()
    gc.collect()


def _remove_stale_temporaries(name: str, args) -> None:
    """Remove the temporaries that killed writers left in the command's output folder."""
    folder = output_folder(args)
    if folder is None:
        return
    for part in remove_stale_temporaries(folder):
        print(f"{name}: removed a temporary file left by a killed process: {part}", file=sys.stderr)


def _exit_interrupted(name: str) -> None:
    """Say the command was interrupted, flush stdio and leave with 130 / 143 at once."""
    try:
        print(message(name), file=sys.stderr)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    finally:
        os._exit(exit_code())
