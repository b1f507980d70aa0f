"""Signals of a command: SIGINT (exit 130) and SIGTERM (exit 143) at any moment.

:func:`install` runs first in the ``beaminfer`` entry point, before the heavy imports.
From then on a signal

- before the command's work starts (imports, argument parsing) ends the process at
  once: nothing has been written;
- during the work raises KeyboardInterrupt in the main thread, so that the atomic
  writers remove their temporaries and the locks are let go as the stack unwinds
  (:func:`beaminfer.workflow.command.execute` then leaves with the code);
- that finds the main thread inside C code (XLA compiling, NUTS sampling in one XLA
  call, a library import) is seen by a watcher thread woken through
  :func:`signal.set_wakeup_fd`: if the process has not ended :data:`GRACE_S` seconds
  later, the watcher removes this process's temporaries and lock files and ends it;
- a second signal ends the process at once, the same way.

The process always leaves with ``os._exit``: the interpreter's shutdown can crash
(segfault) while JAX compiles in threads or HDF5 files are open.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import threading
import time

from beaminfer.runtime import stage

#: The signals handled, and the exit code of each (128 + the signal's number).
CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: Seconds the watcher gives the main thread to unwind before it ends the process itself.
GRACE_S = 5.0


class _State:
    """The process's signal state (one per process)."""

    def __init__(self):
        self.installed = False
        self.armed = False  # the command's work has started: unwind, do not exit at once
        self.signum: int | None = None
        self.name = "beaminfer"
        self.lock = threading.Lock()
        self.sockets = ()


_STATE = _State()


def exit_code() -> int:
    """The exit code of the signal received (130 when none was: a KeyboardInterrupt)."""
    return CODES.get(_STATE.signum, 130)


def message(name: str | None = None) -> str:
    """The one line said when a signal ends the command."""
    what = "terminated" if _STATE.signum == signal.SIGTERM else "interrupted"
    return f"{name or _STATE.name}: {what}; no half-written file was left (rerun to resume)"


def _clean_up() -> None:
    """Remove this process's live temporaries and lock files (nothing else is open).

    Nothing is imported here (a signal handler that imports can deadlock on the import
    lock an interrupted import holds): a module not yet imported made no temporary and
    holds no lock."""
    files = sys.modules.get("beaminfer.formats.files")
    if files is not None:
        files.remove_own_temporaries()
    rundir = sys.modules.get("beaminfer.workflow.rundir")
    if rundir is not None:
        with contextlib.suppress(Exception):
            rundir.DirLock.release_all()


def hard_exit(code: int | None = None) -> None:
    """Clean up, say the line, flush stdio and leave with the signal's code at once."""
    code = exit_code() if code is None else code
    try:
        with contextlib.suppress(Exception):
            _clean_up()
        with contextlib.suppress(Exception):
            print(message(), file=sys.stderr)
            for stream in (sys.stdout, sys.stderr):
                stream.flush()
    finally:
        os._exit(code)


def on_signal(signum, frame) -> None:
    """The Python-level handler of SIGINT and SIGTERM (main thread)."""
    first = _STATE.signum is None
    if first:
        _STATE.signum = signum
    if not first or not _STATE.armed:
        hard_exit(CODES.get(signum, 130))
    raise KeyboardInterrupt


def _watch(sock: socket.socket) -> None:
    """The watcher thread: ends the process when the main thread cannot (it imports
    nothing: see :func:`_clean_up`)."""

    def critical_depth() -> int:
        files = sys.modules.get("beaminfer.formats.files")
        return files.critical_depth() if files is not None else 0

    while True:
        try:
            data = sock.recv(64)
        except OSError:
            return
        signums = [b for b in data if b in CODES]
        if not signums:
            continue
        if _STATE.signum is None:
            _STATE.signum = signums[0]
        deadline = time.monotonic() + GRACE_S
        while time.monotonic() < deadline or critical_depth() > 0:
            time.sleep(0.05)
        hard_exit()


@contextlib.contextmanager
def handling(*, process: bool = False):
    """Handle SIGINT and SIGTERM inside the block (see the module docstring).

    Installed on the main thread only, with cheap imports only.

    Parameters
    ----------
    process : bool
        The block is the whole process (the ``beaminfer`` executable): on leaving, the
        handlers stay, disarmed, so that a signal that comes while the interpreter shuts
        down (the command's work done) still ends the process with the signal's code
        and one line, instead of Python's KeyboardInterrupt at exit killing it by the
        signal. False: the previous handlers are restored on leaving, so that a library
        caller of ``beaminfer.cli.main`` (the test suite) keeps its own.
    """
    if _STATE.installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, on_signal) for signum in CODES}
    _STATE.installed = True
    sockets = ()
    old_fd = -1
    try:
        reader, writer = socket.socketpair()
        writer.setblocking(False)
        old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
        sockets = (reader, writer)
        threading.Thread(
            target=_watch, args=(reader,), name="beaminfer-signals", daemon=True
        ).start()
    except (ValueError, OSError):  # pragma: no cover - no socketpair: handlers only
        pass
    stage("started")
    try:
        yield
    finally:
        if process:  # the work is over: a signal now ends the process at once
            _STATE.armed = False
            _STATE.sockets = sockets  # the wakeup fd's socket lives as long as the process
        else:
            if sockets:
                signal.set_wakeup_fd(old_fd)
                for s in sockets:
                    s.close()
            for signum, handler in previous.items():
                signal.signal(signum, handler)
            _STATE.__init__()


def arm(name: str) -> None:
    """The command's work starts: signals now unwind the stack (see the module docstring)."""
    _STATE.name = name
    _STATE.armed = True


class Interrupt:
    """Latch of SIGINT and SIGTERM: raise KeyboardInterrupt and remember it.

    An interrupt a library swallows (one landing in a garbage-collector
    callback) still stops the run at the latest at the next step boundary, before that
    step is recorded as done. Use as a context manager; it installs itself only on the
    main thread. Latches nest: an enclosing one learns of an interrupt an inner
    one caught.
    """

    def __init__(self):
        self.hit = False
        self.previous: dict = {}

    def __call__(self, signum, frame):
        """Handle a signal: remember it, then as :func:`on_signal` (unwind or end)."""
        self.hit = True
        on_signal(signum, frame)

    def check(self) -> None:
        """Raise KeyboardInterrupt if an interrupt arrived."""
        if self.hit:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum in CODES:
                self.previous[signum] = signal.signal(signum, self)
        return self

    def __exit__(self, *exc):
        for signum, previous in self.previous.items():
            signal.signal(signum, previous)
        if self.hit:
            for previous in self.previous.values():
                if isinstance(previous, Interrupt):
                    previous.hit = True  # an enclosing latch learns of it too
        return False
