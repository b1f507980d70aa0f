"""Compile each sampler program once across processes: a lock per program, others first.

Processes that share a :class:`~beaminfer.infer.programs.ProgramCache` folder (the
workers of a validation ensemble) need the same compiled NUTS programs, one per model
structure and padded likelihood length. A program no process has compiled costs
seconds of tracing and XLA compilation (docs/benchmarks.md); once one process has
compiled it, the others load it from the folder and JAX's persistent compilation
cache in a fraction of that. Without coordination, workers that meet a new length at
the same time all compile it. :meth:`FirstUse.order` runs a list of fits so that a
program is compiled by one process only: the fits whose program this process already
has run first; a fit whose program no one holds is run under that program's lock (an
``flock`` on a file in ``folder/locks``, released even when the process dies); a fit
whose program another process is compiling is put off until the others are done,
and then waits for that lock. The order changes nothing in a fit's result: each runs
with its own seed and data.
"""

from __future__ import annotations

import contextlib
import hashlib
import weakref
from pathlib import Path

#: the FirstUse of each cache (they live as long as their cache)
_BY_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def program_name(*key) -> str:
    """A file-name-safe digest of what identifies one compiled program.

    Parameters
    ----------
    *key
        The model structure and sampler settings (anything with a stable ``repr``).

    Returns
    -------
    str
        24 hex digits.
    """
    return hashlib.sha256(repr(key).encode()).hexdigest()[:24]


class FirstUse:
    """The programs this process has run, and the cross-process locks of the others.

    Parameters
    ----------
    folder : path-like or None
        Where the lock files are kept (created on first use); None: no other
        process shares the programs, nothing is locked.
    """

    def __init__(self, folder=None):
        self.folder = Path(folder) if folder is not None else None
        self.have: set[str] = set()

    @classmethod
    def of(cls, cache) -> FirstUse:
        """The :class:`FirstUse` of ``cache`` (locks under ``cache.folder/locks``).

        Parameters
        ----------
        cache : ProgramCache or None
            The caller's program cache; None: a fresh FirstUse without locks.

        Returns
        -------
        FirstUse
            The same object for the same cache.
        """
        if cache is None:
            return cls()
        if cache not in _BY_CACHE:
            folder = getattr(cache, "folder", None)
            _BY_CACHE[cache] = cls(None if folder is None else Path(folder) / "locks")
        return _BY_CACHE[cache]

    def _lock(self, name: str, wait: bool):
        """An open, locked file for ``name``; None if another process holds it (and not
        ``wait``) or if locks cannot be made here (then the caller runs unlocked)."""
        try:
            import fcntl

            self.folder.mkdir(parents=True, exist_ok=True)
            f = open(self.folder / f"{name}.lock", "a+")  # noqa: SIM115 - held across yields
        except (ImportError, OSError):
            return contextlib.nullcontext()
        try:
            fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            f.close()
            return None
        except OSError:  # a file system without locks: run unlocked
            f.close()
            return contextlib.nullcontext()
        return f

    def order(self, names: list[str]):
        """Yield the indices of ``names`` in the order to run them (see the module docstring).

        The caller runs fit ``i`` when ``i`` is yielded: the program's lock, if taken,
        is held until the caller asks for the next index (or stops).

        Parameters
        ----------
        names : list of str
            :func:`program_name` of each fit's program.

        Yields
        ------
        int
            Every index once.
        """
        pending = list(range(len(names)))
        while pending:
            ran = False
            for i in list(pending):
                name = names[i]
                lock = (
                    contextlib.nullcontext()
                    if name in self.have or self.folder is None
                    else self._lock(name, wait=False)
                )
                if lock is None:  # another process is compiling it: later
                    continue
                with lock:
                    yield i
                self.have.add(name)
                pending.remove(i)
                ran = True
            if pending and not ran:  # only programs others are compiling are left: wait
                i = pending.pop(0)
                with self._lock(names[i], wait=True):
                    yield i
                self.have.add(names[i])
