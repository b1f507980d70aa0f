"""Process-wide settings, switched on by the command entry point and the test suite.

Nothing in the package changes global state on import. :func:`configure` is the one
place that does: JAX in float64 (positions to 1e-6 rad matter), JAX's persistent
compilation cache in the user's cache folder, and matplotlib's non-interactive Agg
backend. A script that calls the library directly calls :func:`configure` first (or
just :func:`enable_float64`).
"""

from __future__ import annotations

import os
from pathlib import Path


def enable_float64() -> None:
    """Switch JAX to 64-bit floats (idempotent)."""
    import jax

    jax.config.update("jax_enable_x64", True)


def use_agg_backend() -> None:
    """Select matplotlib's file-only Agg backend, so no figure needs a display."""
    import matplotlib

    matplotlib.use("Agg")


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/beaminfer`` (default ``~/.cache/beaminfer``); safe to delete."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "beaminfer"


def enable_compile_cache(root: Path | None = None) -> Path | None:
    """JAX's persistent compilation cache under ``root / "jax"``.

    Parameters
    ----------
    root : pathlib.Path, optional
        Cache folder; :func:`cache_root` by default.

    Returns
    -------
    pathlib.Path or None
        ``root``, or None where the folder cannot be made (a read-only home): the
        run then compiles every time, which is slower but correct.
    """
    import jax

    root = cache_root() if root is None else Path(root)
    try:
        (root / "jax").mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(root / "jax"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    except OSError:  # pragma: no cover - read-only home
        return None
    return root


def configure(*, compile_cache: bool = True) -> Path | None:
    """Float64, the Agg backend and (optionally) the compile cache; returns the cache root."""
    enable_float64()
    use_agg_backend()
    return enable_compile_cache() if compile_cache else None
