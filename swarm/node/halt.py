"""Stopping a run's processes by the plan's stop policy (:func:`swarm.node.plan.stop_groups`).

Each group in turn gets SIGINT, and SIGKILL for any still running :data:`STOP_GRACE` s later;
the next group is not touched until the one before it has ended, so the recorder records the
robots' ends and no client outlives its router.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable, Sequence

from swarm.node.plan import STOP_GRACE

__all__ = ["halt", "to_process", "to_group"]

Send = Callable[[subprocess.Popen, int], None]


def to_process(proc: subprocess.Popen, signum: int) -> None:
    """Signal ``proc`` itself."""
    proc.send_signal(signum)


def to_group(proc: subprocess.Popen, signum: int) -> None:
    """Signal ``proc``'s process group (it leads one: ``start_new_session``)."""
    with contextlib.suppress(ProcessLookupError):  # it ended since the last look
        os.killpg(proc.pid, signum)


def halt(groups: Iterable[Sequence[subprocess.Popen]], send: Send = to_process,
         grace: float = STOP_GRACE) -> list[subprocess.Popen]:
    """Stop ``groups`` one after the other, first first; returns those that had to be killed.

    Parameters
    ----------
    groups : iterable of sequences of Popen
        The processes in stop order (:func:`swarm.node.plan.stop_groups`); those already
        ended are passed over.
    send : callable
        How a signal reaches a process: :func:`to_process` or :func:`to_group`.
    grace : float
        Seconds a group has, from its SIGINT, before SIGKILL.
    """
    killed = []
    for group in groups:
        live = [p for p in group if p.poll() is None]
        for p in live:
            send(p, signal.SIGINT)
        deadline = time.monotonic() + grace
        for p in live:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                send(p, signal.SIGKILL)
                p.wait(5)
                killed.append(p)
    return killed
