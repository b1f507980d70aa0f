"""SIGINT handling of a run: an interrupt stops the run at the latest at the next step."""

from __future__ import annotations

import signal
import threading


class Interrupt:
    """SIGINT handler: raise KeyboardInterrupt and remember it.

    An interrupt a library swallows (one landing in a garbage-collector
    callback) still stops the run at the next step boundary, before that step is
    recorded as done. Use as a context manager; it installs itself only on the
    main thread. Latches nest: an enclosing one learns of an interrupt an inner
    one caught.
    """

    def __init__(self):
        self.hit = False
        self.previous = None

    def __call__(self, signum, frame):
        """Handle SIGINT: remember it and raise KeyboardInterrupt."""
        self.hit = True
        raise KeyboardInterrupt

    def check(self) -> None:
        """Raise KeyboardInterrupt if an interrupt arrived."""
        if self.hit:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self)
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        if self.hit and isinstance(self.previous, Interrupt):
            self.previous.hit = True  # an enclosing latch learns of it too
        return False
