"""Write docs/reference/cli.md: the --help of ``beaminfer`` and of every command.

Run ``python docs/reference/cli_md.py`` after changing a command's options;
tests/test_docs_site.py fails while the page and the commands disagree.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

PAGE = Path(__file__).with_name("cli.md")
#: the help is formatted for this width, whatever the terminal
WIDTH = "100"


def render() -> str:
    """The page's text: one section per command, its --help in a code block."""
    os.environ["COLUMNS"] = WIDTH
    from beaminfer.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parts = [
        "# Command line\n",
        "Every command's `--help`, as the installed `beaminfer` prints it. This page is "
        "written by `python docs/reference/cli_md.py` (a test keeps it in sync with the "
        "commands). A user error prints one line, `beaminfer COMMAND: error: ...`, and exits "
        "with 2; an interrupt exits with 130.\n",
        "## beaminfer\n",
        "```text\n" + parser.format_help().rstrip() + "\n```\n",
    ]
    for name, command in sub.choices.items():
        parts.append(f"## beaminfer {name}\n")
        parts.append("```text\n" + command.format_help().rstrip() + "\n```\n")
    return "\n".join(parts)


def main() -> int:
    """Write the page; print its path."""
    PAGE.write_text(render())
    print(PAGE)
    return 0


if __name__ == "__main__":
    sys.exit(main())
