"""Shared by the examples: the command-line options of small demonstration runs.

Draw counts come from the command line or, failing that, from the environment
variables ``BEAMINFER_EXAMPLE_DRAWS`` / ``BEAMINFER_EXAMPLE_WARMUP`` /
``BEAMINFER_EXAMPLE_CHAINS`` (the test suite sets them small).
"""

from __future__ import annotations

import argparse
import os


def parser(description: str) -> argparse.ArgumentParser:
    """An argument parser with ``--draws``, ``--warmup``, ``--chains`` and ``--out``."""
    p = argparse.ArgumentParser(description=description)
    env = os.environ.get
    p.add_argument("--draws", type=int, default=int(env("BEAMINFER_EXAMPLE_DRAWS", 1000)))
    p.add_argument("--warmup", type=int, default=int(env("BEAMINFER_EXAMPLE_WARMUP", 500)))
    p.add_argument("--chains", type=int, default=int(env("BEAMINFER_EXAMPLE_CHAINS", 2)))
    p.add_argument("--out", default="example_out", help="output folder")
    return p
