"""The ``beaminfer`` command line.

Each sub-command lives in its own module ``beaminfer.cli.<name>`` exposing
``add_parser(subparsers)``; this module only collects them. User errors
(:class:`~beaminfer.errors.BeamInferError`) print one line and exit with 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from beaminfer import __version__

#: Sub-command modules, in the order ``--help`` lists them.
COMMANDS = (
    "run",
    "report",
    "simulate",
    "fit",
    "sample",
    "compare",
    "budget",
    "shape",
    "validate",
    "campaign",
    "focalplane",
    "straylight",
    "cmb",
    "window",
    "export",
    "import_tod",
    "ephemeris",
    "noise",
    "paper",
)


def build_parser() -> argparse.ArgumentParser:
    """The ``beaminfer`` parser with every sub-command of :data:`COMMANDS`."""
    from beaminfer.cli.args import Parser

    parser = Parser(
        prog="beaminfer",
        description="In-flight beam reconstruction from planet transits "
        "(Burigana et al. 2000 and beyond).",
    )
    parser.add_argument("--version", action="version", version=f"beaminfer {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"beaminfer.cli.{name}").add_parser(sub)
    return parser


def main(argv=None, *, process: bool = False) -> int:
    """Run one command; returns its exit code (2 for a user error, 130 when interrupted).

    See :func:`beaminfer.workflow.command.execute`. SIGINT and SIGTERM are handled
    from here on, before any heavy import (:mod:`beaminfer.workflow.interrupt`);
    ``process`` (:func:`entry`) keeps them handled until the process has ended.
    """
    from beaminfer.workflow.interrupt import handling

    with handling(process=process):
        from beaminfer.workflow.command import execute

        return execute(build_parser, argv)


def entry() -> None:
    """The ``beaminfer`` executable (and ``python -m beaminfer.cli``): :func:`main`, then
    exit with its code. A signal that comes after the command's work, while the
    interpreter shuts down, ends the process with the signal's code and one line."""
    sys.exit(main(process=True))


if __name__ == "__main__":  # pragma: no cover
    entry()
