"""Figures drawn beside the runs: one thread of the parent draws while the workers simulate.

A study's parent spends seconds simulating a figure's run and rendering PNGs between the
pool's stages, with both workers idle. :class:`Drawer` takes those calls instead and runs
them in order on one thread (matplotlib's pyplot is not for concurrent use, one thread at a
time is), while the parent goes on to hand the pool its next stage and waits on it, holding
no lock. :meth:`Drawer.finish` waits for the calls so far and raises the first error; leaving its
``with`` block does too, or after an error drops the calls not begun.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


def now(fn: Callable[..., Any], *args: Any) -> None:
    """Draw at once, in this thread (what a study does without a :class:`Drawer`)."""
    fn(*args)


class Drawer:
    """``drawer(fn, *args)`` runs ``fn(*args)`` on the drawing thread, after the calls before."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="figures")
        self._calls: list[Future] = []

    def __call__(self, fn: Callable[..., Any], *args: Any) -> None:
        self._calls.append(self._pool.submit(fn, *args))

    def finish(self) -> None:
        """Wait for every call so far; the first one that failed raises its error here."""
        calls, self._calls = self._calls, []
        for call in calls:
            call.result()

    def __enter__(self) -> Drawer:
        return self

    def __exit__(self, kind: type | None, *_: object) -> None:
        """Normally: wait for the calls (their errors raise). After an error: drop the calls
        not begun, so that a failed study does not go on drawing."""
        try:
            if kind is None:
                self.finish()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
