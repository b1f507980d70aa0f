"""Argument types of the command line: every count, seed, level and bound is checked as
it is parsed, before any work; a bad one is refused on one line naming the flag
(``beaminfer CMD: error: argument --flag: <why>``, exit code 2, see :class:`Parser`).
"""

from __future__ import annotations

import argparse
import math
import sys

from beaminfer.beams import registry

#: The largest seed: numpy's ``default_rng`` and JAX's ``PRNGKey`` take 0 .. 2**32 - 1.
SEED_MAX = 2**32 - 1


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (no usage block), exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        """Print ``PROG: error: MESSAGE`` on stderr and exit with 2."""
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _fail(text: str):
    raise argparse.ArgumentTypeError(text)


def _integer(text: str) -> int:
    try:
        value = float(text) if any(c in text for c in ".eE") else int(text, 10)
    except (TypeError, ValueError):
        _fail(f"must be an integer, not {text!r}")
    if isinstance(value, float) and (not math.isfinite(value) or value != int(value)):
        _fail(f"must be an integer, not {text!r}")
    return int(value)


def count(minimum: int = 1, maximum: int | None = None):
    """An integer in ``[minimum, maximum]`` (``maximum`` None: no upper bound)."""

    def parse(text: str) -> int:
        value = _integer(text)
        if value < minimum or (maximum is not None and value > maximum):
            upper = f" and <= {maximum}" if maximum is not None else ""
            _fail(f"must be >= {minimum}{upper}, got {value}")
        return value

    parse.__name__ = "count"
    return parse


def seed(text: str) -> int:
    """A random seed: an integer in 0 .. :data:`SEED_MAX` (what numpy and JAX accept)."""
    value = _integer(text)
    if not 0 <= value <= SEED_MAX:
        _fail(f"a seed must be in 0 .. 2**32 - 1 = {SEED_MAX}, got {value}")
    return value


def number(minimum: float | None = None, maximum: float | None = None, *, strict: bool = True):
    """A finite float above ``minimum`` (``strict``: ``>``, else ``>=``), at most ``maximum``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except (TypeError, ValueError):
            _fail(f"must be a number, not {text!r}")
        if not math.isfinite(value):
            _fail(f"must be finite, got {text!r}")
        if minimum is not None and (value <= minimum if strict else value < minimum):
            _fail(f"must be {'>' if strict else '>='} {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            _fail(f"must be <= {maximum:g}, got {value:g}")
        return value

    parse.__name__ = "number"
    return parse


def lmax(text: str) -> int:
    """A band limit >= 2 whose window fits the memory available now (its (lmax + 1)^2
    covariance alone: :mod:`beaminfer.products.window.memory`; the draws are counted once
    the posteriors are read)."""
    from beaminfer.products.window.memory import memory_problem

    value = _integer(text)
    if value < 2:
        _fail(f"must be >= 2, got {value}")
    problem = memory_problem(value)
    if problem is not None:
        _fail(problem)
    return value


#: The types the commands share (argparse names the flag: "argument --chains: ...").
COUNT, COUNT0 = count(1), count(0)  # >= 1, >= 0
#: ``--order-cap``: a Gauss-Hermite order the registry knows.
ORDER_CAP = count(registry.MIN_ORDER, registry.MAX_ORDER)
POS, NONNEG = number(0.0), number(0.0, strict=False)  # > 0, >= 0
FRACTION = number(0.0, 1.0, strict=False)
SEED, LMAX = seed, lmax
