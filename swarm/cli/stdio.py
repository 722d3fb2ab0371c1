"""Standard output that may die first: a closed terminal or a reader gone never stops a run.

After a hang-up the terminal is gone and every write to it fails (``EIO``); a pipe whose reader
left fails with ``EPIPE``. A launch still has its summary, report and plots to write then, and
a recorder its exit code to give: :func:`forgive_lost_output` makes ``sys.stdout`` and
``sys.stderr`` drop what cannot be written. The first failed write points the descriptor at
``/dev/null``, so everything later (rich's console, the interpreter's last flush at exit) goes
there instead of raising.
"""

from __future__ import annotations

import os
import sys
from typing import Any, TextIO


class _Forgiving:
    """A text stream that, once a write to it fails, sends itself to ``/dev/null``."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError:
            self._lost()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError:
            self._lost()

    def _lost(self) -> None:
        try:
            fd = self._stream.fileno()
            null = os.open(os.devnull, os.O_WRONLY)
        except (OSError, ValueError):  # no descriptor (a test's capture): nothing to redirect
            return
        os.dup2(null, fd)
        os.close(null)
        try:  # what is still buffered goes to /dev/null now, not to the exit's last flush
            self._stream.flush()
        except OSError:
            pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def forgive_lost_output() -> None:
    """Wrap ``sys.stdout`` and ``sys.stderr`` (once) so that a dead reader cannot raise."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, _Forgiving):
            setattr(sys, name, _Forgiving(stream))
