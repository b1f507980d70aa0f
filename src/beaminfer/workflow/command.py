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
    An interrupt (SIGINT) ends the process itself with 130, once the atomic writers
    have removed their temporary files: stdio is flushed and the interpreter left
    with ``os._exit``, as its shutdown can crash while JAX compiles in threads.
    """
    from beaminfer.workflow.interrupt import Interrupt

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
            from beaminfer.runtime import enable_float64, use_agg_backend

            if getattr(args, "uses_jax", True):  # False: the command never loads JAX
                enable_float64()
            use_agg_backend()
            _remove_stale_temporaries(name, args)
            interrupt.check()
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
    """Say the command was interrupted, flush stdio and leave with 130 at once."""
    import os

    try:
        print(f"{name}: interrupted; no partial output was left", file=sys.stderr)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    finally:
        os._exit(130)
