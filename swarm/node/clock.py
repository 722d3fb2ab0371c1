"""A robot's clock: seconds since the run's shared epoch, on the monotonic clock.

The epoch is a wall-clock instant (Unix time, s) that every process of a run agrees on; each
process maps it once onto its own monotonic clock, so its loop is immune to wall-clock steps
while its stamps stay comparable with the other processes' (to within their clocks' offset,
zero on one machine). :class:`Deadlines` keeps a loop's slots on that clock: which one a tick
runs for, which ones it missed, and which ticks ran late.
"""

from __future__ import annotations

import math
import time

SHORT_WAIT = 0.02  # s: waits up to this long are plain sleeps (see RunClock.sleep_until)
PAIR_SPREAD = 20e-6  # s: two clocks read within this are read at one instant
PAIR_TRIES = 4


def mono_and_wall_ns() -> tuple[float, int]:
    """``time.monotonic()`` (s) and ``time.time_ns()`` at one instant.

    Read as monotonic, wall, monotonic until the two monotonic reads lie within
    :data:`PAIR_SPREAD` (at most :data:`PAIR_TRIES` times; the last pair otherwise), the wall
    read then paired with their midpoint. Two reads in a row can be a whole time slice apart
    when the thread is preempted between them, on a busy machine now and then: a tick's arrival
    times would then all move by milliseconds, and a process's run clock would keep such an
    offset for its whole run.
    """
    for _ in range(PAIR_TRIES):
        before = time.monotonic()
        wall_ns = time.time_ns()
        after = time.monotonic()
        if after - before <= PAIR_SPREAD:
            break
    return (before + after) / 2, wall_ns


class RunClock:
    """Time since ``epoch`` (Unix s), read from ``time.monotonic``.

    The epoch may be set later with :meth:`start` (a robot waiting for the run's start
    signal); until then :meth:`now` is ``-inf`` and :attr:`started` is False.
    """

    def __init__(self, epoch: float | None = None) -> None:
        self.epoch: float | None = None
        self._mono0 = math.inf
        if epoch is not None:
            self.start(epoch)

    @property
    def started(self) -> bool:
        return self.epoch is not None

    def start(self, epoch: float) -> None:
        """Fix the epoch (Unix s); later calls are ignored (the start signal is repeated)."""
        if self.epoch is None:
            mono, wall_ns = mono_and_wall_ns()
            self._mono0 = mono + (epoch - wall_ns / 1e9)
            self.epoch = epoch

    def now_and_wall_ns(self) -> tuple[float, int]:
        """The run time (s) and the wall clock (ns since the Unix epoch) at one instant."""
        mono, wall_ns = mono_and_wall_ns()
        return mono - self._mono0, wall_ns

    def now(self) -> float:
        """Seconds since the epoch (negative before it, ``-inf`` before :meth:`start`)."""
        return time.monotonic() - self._mono0

    def sleep_until(self, t: float, stop=None) -> None:
        """Sleep until run time ``t`` s, returning early when ``stop`` (a StopFlag) is set."""
        # Waits in slices of at most a second: the wait returns on time even for an absurd
        # target (threading.Event.wait overflows on huge timeouts) and stays interruptible.
        # A short wait (a tick's) is a plain sleep: a 100 Hz loop waiting on an Event cost
        # 0.6-0.7 % of a core here against 0.4-0.5 % sleeping (the Event makes and takes a
        # lock per wait), in each of 40 robots. The loop looks at the flag when it wakes:
        # a signal, or a set from another thread, is seen at most SHORT_WAIT s late.
        while True:
            delay = t - self.now()
            if not delay > 0:
                return
            if delay <= SHORT_WAIT:
                time.sleep(delay)
            elif stop is not None:
                if stop.wait(min(delay, 1.0)):
                    return
            else:
                time.sleep(min(delay, 1.0))


LATE_SHARE = 0.5  # of a period: a tick that starts later than this after its slot is late


class Deadlines:
    """Which slot ``k * dt + offset`` (s of run time) each tick of a loop runs for, and how the
    loop keeps them: ticks *missed* and ticks run *late*.

    ``offset`` (s, in ``[0, dt)``) is the robot's phase within the period
    (:func:`swarm.agent.phase.tick_offsets`: a follower ticks a little after its leaders, so
    it uses their state of the same period); missed and late are counted against the shifted
    slots, and the loop's stamps stay the actual tick times.

    A tick that starts one or more whole periods after the slot due skips the slots gone by:
    they are **missed** (never run; counted here) and the tick runs for the newest slot it has
    reached. A tick that runs but starts more than :data:`LATE_SHARE` of a period after the
    slot it runs for (after any skip) is **late**: it is counted, and it still runs.

    Half a period, because that is halfway from on time to missed: such a tick's time rounds
    to the next slot rather than its own, and its robot held the previous inputs for more than
    1.5 periods, half again what the discrete-time law was designed for. It is also far above
    the wake-up jitter of a machine with cores to spare (tens of microseconds against the 5 ms
    of half a period at 100 Hz), so late ticks count real delays (load, a paused process, a
    garbage collection) rather than scheduler noise. Missed ticks alone would not show a loop
    that keeps every slot but runs each one most of a period late.
    """

    def __init__(self, dt: float, offset: float = 0.0) -> None:
        self.dt, self.offset = dt, offset
        self.k = 0  # the slot due
        self.missed = 0
        self.late = 0

    def catch_up(self, t: float) -> None:
        """Skip, and count as missed, the slots wholly gone by at run time ``t`` (s)."""
        behind = math.floor((t - self.offset) / self.dt) - self.k
        if behind >= 1:
            self.missed += behind
            self.k += behind

    def begin(self, t: float) -> None:
        """A tick runs from run time ``t`` (s) for the slot due: count it if it is late."""
        if t - self.slot() > LATE_SHARE * self.dt:
            self.late += 1

    def slot(self) -> float:
        """The run time (s) of the slot due."""
        return self.k * self.dt + self.offset

    def next(self) -> float:
        """The next slot's run time (s), to sleep until."""
        self.k += 1
        return self.slot()
