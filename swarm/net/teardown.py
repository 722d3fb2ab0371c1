"""Zenoh teardown within a deadline.

Undeclaring an entity or closing a session can wedge inside Zenoh: its runtime waits on a lock
that another of its tasks holds (upstream reports: eclipse-zenoh/zenoh-c#1308,
dora-rs/dora#2776), and a process told to stop then never exits. Here each teardown step runs in
a daemon thread that the caller waits for at most :data:`TEARDOWN_S`; a step that does not
finish in time is reported on stderr with the stacks of every Python thread (to find where
it stuck), and once one step has wedged the later ones are skipped, since they would wait on
the same runtime. :func:`wedged` then tells the command line to end the process with
``os._exit`` (:func:`swarm.cli.main`), because an orderly interpreter exit would wait for that
runtime too.

So a process's own work (the recorder's file, a robot's last messages) must be finished before
its teardown begins: it is the one part that may be cut short.
"""

from __future__ import annotations

import faulthandler
import sys
import threading
import traceback
from collections.abc import Callable
from typing import Any

TEARDOWN_S = 5.0  # s one step may take (each takes milliseconds unless Zenoh is wedged)

_wedged = threading.Event()


def within(step: Callable[[], object], what: str, timeout: float = TEARDOWN_S) -> bool:
    """Run ``step`` (an ``undeclare`` or ``close``) and wait for it at most ``timeout`` s.

    Returns True when it finished (an exception it raised is swallowed: an entity whose
    session is already closing may refuse), False when it did not finish in time or was skipped
    because an earlier step wedged.
    """
    if _wedged.is_set():
        return False
    done = threading.Event()

    def run() -> None:
        try:
            step()
        except Exception:  # noqa: BLE001 - teardown is best effort, like a finally
            pass
        finally:
            done.set()

    threading.Thread(target=run, name=f"teardown: {what}", daemon=True).start()
    if done.wait(timeout):
        return True
    _wedged.set()
    sys.stderr.write(f"swarm: Zenoh did not finish {what} within {timeout:g} s; the process "
                     "exits without it (stacks follow)\n")
    try:
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    except (OSError, ValueError):  # a stderr without a file descriptor (captured)
        for ident, frame in sys._current_frames().items():
            sys.stderr.write(f"Thread {ident:#x}:\n" + "".join(traceback.format_stack(frame)))
    sys.stderr.flush()
    return False


def undeclare(declared: list[tuple[str, Any]], owner: str) -> None:
    """Undeclare ``(what, entity)`` pairs, the last declared first, each :func:`within` the
    deadline (``owner``, e.g. ``"robot r2"``, names them in the report of one that wedges)."""
    for what, entity in reversed(declared):
        within(entity.undeclare, f"undeclaring {owner}'s {what}")


def wedged() -> bool:
    """Whether a teardown step of this process did not finish (see the module)."""
    return _wedged.is_set()
