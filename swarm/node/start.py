"""The start protocol of a run, the one ``swarm launch``, ``swarm start`` and docker compose use.

1. **Who must be alive** (:func:`expected`): every robot of the formation, each holding its
   liveliness token ``swarm/<formation>/<robot>/alive``, and, unless told otherwise, the
   recorder, holding ``swarm/<formation>/.recorder/alive``. Robots and the recorder declare
   their tokens only once their subscribers exist, so whoever is alive will hear the start.
2. **How long to wait** (:func:`wait_alive`): at most :data:`ALIVE_TIMEOUT` s unless the caller
   says otherwise; the answer is who is still missing (:func:`not_alive` says it in one line).
3. **The epoch** (:class:`StartSignal`): :data:`LEAD` s after the moment everyone is alive,
   so every process has the epoch before its first tick.
4. **The repeats**: ``Start(formation, epoch)`` is put on ``swarm/<formation>/start`` every
   :data:`RESEND_EVERY` s from then until :data:`RESEND_UNTIL` s after the epoch, so a
   subscriber that the first put missed still gets it. Receivers keep the first plausible
   epoch (:func:`swarm.wire.bounds.epoch_problem`: within ``[-5, +10]`` s of their wall
   clock) and ignore the repeats; the recorder records nothing before it has one.

``swarm launch`` calls :func:`wait_alive` with a progress callback (its status line, its own
children's deaths) and :meth:`StartSignal.pump` from its live-board loop; ``swarm start``
(which docker compose runs as its ``start`` service) calls :func:`wait_alive` and
:func:`send_start`. Both use the constants below and no others.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING

from swarm.net import keys
from swarm.net.stop import StopFlag
from swarm.wire.messages import Start, encode

if TYPE_CHECKING:  # Zenoh loads only when a router or a starter runs, not for `swarm sim`
    import zenoh

    from swarm.config import Config

RECORDER = ".recorder"  # the recorder's chunk in keys.recorder_alive_key; no robot id has a dot

# Long enough for a formation's processes to import and connect on a small, busy machine (a
# dozen interpreters on two cores) or for containers to come up; a process that dies on the
# way is the caller's to notice sooner (launch watches its children). launch and swarm start
# share it: a machine slow enough for the one is as slow for both.
ALIVE_TIMEOUT = 120.0  # s
POLL = 0.05  # s between looks at who is alive

LEAD = 0.5  # s from the first Start to the epoch: far more than a hop through a router takes
# A subscriber that appears mid-window waits at most this for the next copy: 10 ticks at
# 100 Hz, well below the half second of missed ticks that marks a robot's rate as not kept.
RESEND_EVERY = 0.1  # s
# The window closes 2 s after the epoch. 1 s would be enough when the processes share the
# starter's machine; a container network or a loaded host can deliver a subscriber's
# declaration later than the tokens that made the starter start: with 2 s, a robot that the
# first copies missed still runs on the run's epoch (late, and the analysis says so) instead
# of waiting out its start timeout, and a late recorder still records the run. It must close
# well before the receivers' EPOCH_PAST (5 s), past which a repeat is refused, counted by the
# robots and recorded as a rejected start: a false alarm. The 3 s left are six times the
# clock offset between machines that the bounds tolerate (FUTURE, 0.5 s). launch loses
# nothing by the longer window: it repeats from a loop that runs anyway.
RESEND_UNTIL = 2.0  # s after the epoch


def expected(config: Config, recorder: bool = True) -> set[str]:
    """Who must be alive before the run starts: the robot ids, and :data:`RECORDER`."""
    return {r.id for r in config.robots} | ({RECORDER} if recorder else set())


def not_alive(missing: Iterable[str], timeout: float) -> str:
    """The one line that says who was not alive in time: ``not alive after 4 s: .recorder, r2``."""
    return f"not alive after {timeout:g} s: {', '.join(sorted(missing))}"


def wait_alive(session: zenoh.Session, formation: str, want: set[str],
               timeout: float = ALIVE_TIMEOUT, stop: StopFlag | None = None,
               progress: Callable[[set[str]], None] | None = None) -> set[str]:
    """Block until everyone in ``want`` holds a liveliness token; returns who is still missing.

    Parameters
    ----------
    session : zenoh.Session
        Any session that can see the formation's tokens (launch's router, a client).
    formation : str
        The formation's name.
    want : set of str
        Robot ids, and :data:`RECORDER` for the recorder (see :func:`expected`).
    timeout : float
        Give up after this many seconds (monotonic clock).
    stop : StopFlag, optional
        Give up as soon as it is set (a signal); the caller tells that from a timeout.
    progress : callable, optional
        Called every :data:`POLL` s in the waiting thread with a copy of who is alive so far;
        what it raises ends the wait (and propagates) with the subscriber undeclared.

    Returns
    -------
    set of str
        The names in ``want`` without a token when the wait ended: empty if all are alive.
    """
    import zenoh

    alive: set[str] = set()

    def on_alive(sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed[1] in want:  # made-up names are not kept
            (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(parsed[1])

    # history=True: tokens declared before this subscriber count too.
    sub = session.liveliness().declare_subscriber(keys.alive_glob(formation), on_alive,
                                                  history=True)
    deadline = time.monotonic() + timeout
    try:
        while not want <= alive and time.monotonic() < deadline:
            if progress is not None:
                progress(set(alive))
            if stop is None:
                time.sleep(POLL)
            elif stop.wait(POLL):
                break
    finally:
        sub.undeclare()
    return want - alive


class StartSignal:
    """A run's epoch, and its Start message put again and again while the window is open.

    The epoch is fixed when the object is made: :data:`LEAD` s later (Unix time, s). Call
    :meth:`pump` as often as you like (launch: every pass of its live loop); it puts the
    message when one is due, every :data:`RESEND_EVERY` s, and says whether the window, which
    ends :data:`RESEND_UNTIL` s after the epoch, is still open.
    """

    def __init__(self, formation: str) -> None:
        self.formation = formation
        self.epoch = time.time() + LEAD
        self.puts = 0
        self._key = keys.start_key(formation)
        self._payload = encode(Start(formation, self.epoch))
        self._first = self.epoch - LEAD
        self._next = -math.inf

    @property
    def closes(self) -> float:
        """When the resend window closes (Unix s)."""
        return self.epoch + RESEND_UNTIL

    def pump(self, session: zenoh.Session) -> bool:
        """Put the Start if one is due; ``True`` while the window is open, ``False`` after."""
        now = time.time()
        if now >= self.closes:
            return False
        if now >= self._next:
            session.put(self._key, self._payload)
            self.puts += 1
            # On the grid of RESEND_EVERY from the first put: a late call sends once, no burst.
            slot = math.floor((now - self._first) / RESEND_EVERY) + 1
            self._next = self._first + slot * RESEND_EVERY
        return True

    def due_in(self) -> float:
        """Seconds until the next put is due (0 if it is due now)."""
        return max(0.0, min(self._next, self.closes) - time.time())


def send_start(session: zenoh.Session, formation: str, stop: StopFlag | None = None) -> float:
    """Start the run: put the epoch over the whole resend window (:class:`StartSignal`).

    Blocks for about ``LEAD + RESEND_UNTIL`` s, less if ``stop`` is set (the receivers have
    the epoch from the first put; the repeats are for late subscribers). Returns the epoch
    (Unix s).
    """
    start = StartSignal(formation)
    while start.pump(session):
        if stop is None:
            time.sleep(start.due_in())
        elif stop.wait(start.due_in()):
            break
    return start.epoch
