"""``python -m beaminfer.cli``: the command line."""

from beaminfer.cli import entry

entry()
