"""The stop flag of a process loop: set by SIGINT/SIGTERM or by hand, with no Zenoh in it
(so the command-line layer can hold one without loading Zenoh)."""

from __future__ import annotations

import signal
import threading


class StopFlag:
    """Set by SIGINT/SIGTERM (when installed in the main thread) or by :meth:`set`.

    Process loops poll it (or wait on it) so they end their loop, and sessions are closed by
    the ``finally`` of :func:`open_session`, instead of dying with a subscriber still holding
    the process open.
    """

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signal: int | None = None
        if install and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._handle)

    def _handle(self, signum: int, _frame: object) -> None:
        self.signal = signum
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None) -> bool:
        return self._event.wait(timeout)
