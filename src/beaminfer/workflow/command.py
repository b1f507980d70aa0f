"""One command's session: the interrupt latch, runtime settings, stale temporaries, errors.

:func:`execute` is what ``beaminfer`` runs for every sub-command (``beaminfer.cli``
only collects the sub-commands' parsers).
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

from beaminfer.errors import BeamInferError


def execute(build_parser, argv=None) -> int:
    """Parse ``argv`` with ``build_parser()`` and run the command it names.

    Parameters
    ----------
    build_parser : callable
        Returns the ``argparse`` parser; each sub-command sets ``func`` (and optionally
        ``out_folder``).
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
    from beaminfer.runtime import stage
    from beaminfer.workflow.interrupt import Interrupt, arm

    name = "beaminfer"
    try:
        # the latch: an interrupt a library swallows (one landing in JAX's garbage-
        # collector callback while it is imported) still ends the command with 130
        with Interrupt() as interrupt, _latched_interrupts_quiet():
            parser = build_parser()
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                parser.print_help()
                return 2
            name = f"beaminfer {args.command}"
            stage("parsed")
            from beaminfer.runtime import enable_float64, use_agg_backend

            enable_float64()
            use_agg_backend()
            stage("imported")
            arm(name)
            _remove_stale_temporaries(name, args)
            interrupt.check()
            stage("command")
            code = int(args.func(args) or 0)
            interrupt.check()
            return code
    except BeamInferError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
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
    """The output folder of a parsed command: its ``out_folder(args)``, else ``--out``."""
    folder = getattr(args, "out_folder", None)
    if callable(folder):
        return Path(folder(args))
    out = getattr(args, "out", None)
    return Path(out) if out else None


def _remove_stale_temporaries(name: str, args) -> None:
    """Remove the temporaries that killed writers left in the command's output folder."""
    from beaminfer.formats.files import remove_stale_temporaries

    folder = output_folder(args)
    if folder is None:
        return
    for part in remove_stale_temporaries(folder):
        print(f"{name}: removed a temporary file left by a killed process: {part}", file=sys.stderr)


def _exit_interrupted(name: str) -> None:
    """Say the command was interrupted, flush stdio and leave with 130 / 143 at once."""
    import os

    from beaminfer.workflow.interrupt import exit_code, message

    try:
        print(message(name), file=sys.stderr)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    finally:
        os._exit(exit_code())
