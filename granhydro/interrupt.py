"""Ctrl-C at a step boundary: the run loops of ``granhydro run`` and ``dsmc run`` stop cleanly with a checkpoint."""
from __future__ import annotations

import signal
import threading


class DeferredInterrupt:
    """Ctrl-C (SIGINT) while a step runs is taken at the end of the step (main thread only).

    ``pending`` is set by the first Ctrl-C; the run loop then stops cleanly with a checkpoint.
    A second Ctrl-C raises ``KeyboardInterrupt`` at once (the state may then be torn: no checkpoint).
    Outside the main thread (no signal handler can be set) Ctrl-C is not seen and nothing changes.
    """

    def __init__(self):
        self.pending = False
        self._old = None

    def _handler(self, signum, frame):
        if self.pending:
            raise KeyboardInterrupt
        self.pending = True

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            try:
                self._old = signal.signal(signal.SIGINT, self._handler)
            except ValueError:  # pragma: no cover - embedded interpreters
                self._old = None
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False
