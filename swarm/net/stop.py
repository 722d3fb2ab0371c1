"""The stop flag of a process loop: set by SIGINT, SIGTERM or SIGHUP or by hand, with no Zenoh
in it (so the command-line layer can hold one without loading Zenoh).

SIGHUP (the terminal closed) stops a process as SIGTERM does: it finishes what it writes
instead of dying with it half done. A process started with SIGHUP ignored (``nohup``) keeps it
ignored.
"""

from __future__ import annotations

import os
import signal
import threading

_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_installed: StopFlag | None = None  # the flag the signals set (the last one installed)


class StopFlag:
    """Set by SIGINT, SIGTERM or SIGHUP (when installed in the main thread) or by :meth:`set`.

    Process loops poll it (or wait on it) so they end their loop, and sessions are closed by
    the ``finally`` of :func:`open_session`, instead of dying with a subscriber still holding
    the process open.

    The signal handler takes no lock. A Python signal handler runs between two bytecodes of
    the main thread, and that thread may hold the lock the handler would take:
    ``threading.Event.wait`` holds its condition's lock as it returns from a timed wait, so a
    handler calling ``Event.set`` there waits for itself forever. A loop that waited 0.5 ms at
    a time hung so in 1 of 100 to 400 stops (tests/test_stop.py), a recorder in a lab run and
    in CI (its file never finished). So the handler only notes the signal; the interpreter's
    wakeup fd (``signal.set_wakeup_fd``, written by its C-level handler) wakes a thread of
    this flag's, which sets the event from outside the main thread.
    """

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signal: int | None = None
        self._wakeup: int | None = None  # write end of the wakeup pipe, while installed
        if install and threading.current_thread() is threading.main_thread():
            self._install()

    def _install(self) -> None:
        global _installed
        read, write = os.pipe()  # not inherited by children (PEP 446); pipe2 is Linux-only
        os.set_blocking(write, False)  # set_wakeup_fd's requirement; the reader blocks
        signal.set_wakeup_fd(write, warn_on_full_buffer=False)
        for sig in _SIGNALS:
            if not (sig == signal.SIGHUP and signal.getsignal(sig) == signal.SIG_IGN):
                signal.signal(sig, self._handle)
        if _installed is not None:
            _installed._uninstall()
        _installed, self._wakeup = self, write
        threading.Thread(target=self._watch, args=(read,), name="stop flag: signals",
                         daemon=True).start()

    def _uninstall(self) -> None:
        # Its watcher reads end-of-file and ends.
        write, self._wakeup = self._wakeup, None
        if write is not None:
            os.close(write)

    def _watch(self, read: int) -> None:
        with os.fdopen(read, "rb", buffering=0) as pipe:
            while byte := pipe.read(1):  # one byte per signal caught: its number
                if byte[0] in _SIGNALS:
                    self.signal = byte[0]
                    self._event.set()

    def _handle(self, signum: int, _frame: object) -> None:
        self.signal = signum  # a plain store: see the class docstring

    def set(self) -> None:
        """Set the flag (from any thread, not from a signal handler)."""
        self._event.set()

    def is_set(self) -> bool:
        return self.signal is not None or self._event.is_set()

    def wait(self, timeout: float | None) -> bool:
        """Wait until the flag is set or ``timeout`` s have passed (``None``: no limit);
        returns whether it is set."""
        return self.is_set() or self._event.wait(timeout) or self.is_set()
