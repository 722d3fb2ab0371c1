"""A robot's intake: its leaders' samples wait in Zenoh until the robot's tick drains them.

Each leader's state subscriber keeps what arrives in a Zenoh ring channel (:data:`RING`
samples, the oldest dropped first); the robot's loop drains every ring at the top of its tick
and hands each payload to its :class:`~swarm.wire.inbox.LeaderInbox` with the sample's
arrival time. No Python runs on Zenoh's thread per sample: a callback per sample costs an
``l-l`` follower half of its Zenoh thread's CPU (a switch into the interpreter, cold, for each
of its 200 samples a second; docs/benchmarks.md). A drain takes at most
:data:`RING` samples per leader, so a flood on a leader's key costs a bounded share of each
tick (the rest of the flood is dropped by the ring, uncounted) and never holds the tick up.

The arrival time is the router's timestamp of the sample (the router stamps a sample that
comes without one; robots never stamp theirs), taken back to the robot's run clock
(:func:`arrival`), so the latency part of the age of leader data at use
(:class:`~swarm.wire.messages.LinkStats`) and the emulated delay of an impaired link count
from when the sample reached the router, not from the tick that found it. A stamp is believed
only between the previous drain (less a period: the last hop) and now: a publisher may set its
own stamp, and a router's clock may be off this machine's, and either may then move an
arrival by at most about a period. A sample without a stamp, or with one outside that window,
arrives when it is drained.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import zenoh

from swarm.net.stamps import STAMP_WINDOW_NS, router_ns
from swarm.wire.inbox import LeaderInbox

RING = 256  # samples per leader: 2.5 s of a 100 Hz leader, or a 25 kHz flood's share of a tick


def arrival(sample: zenoh.Sample, now: float, wall_ns: int, earliest: float) -> float:
    """When ``sample`` arrived, in run time (s): its router stamp if that falls within
    ``[earliest, now]``, else ``now``.

    ``now`` (run time, s) and ``wall_ns`` (the wall clock, ns since the Unix epoch) are read
    at one instant (:func:`swarm.node.clock.mono_and_wall_ns`): the stamp's age on this
    machine's wall clock is taken off ``now``, so the run clock's own origin (monotonic) never
    meets the wall clock's.
    """
    ns = router_ns(sample)
    if ns is None:
        return now
    at = now - (wall_ns - ns) / 1e9
    return at if earliest <= at <= now else now


class Intake:
    """The state subscribers of a robot's leaders, drained by its loop.

    Parameters
    ----------
    session : zenoh.Session
        The robot's session.
    boxes : iterable of (key, LeaderInbox)
        Each leader's state key and the inbox its samples go to.
    clock : callable
        The run time (s) and the wall clock (ns since the Unix epoch) read at one instant
        (:meth:`swarm.node.clock.RunClock.now_and_wall_ns`).
    period : float
        The control period (s): how far before the previous drain a stamp is still believed.
    """

    def __init__(self, session: zenoh.Session, boxes: Iterable[tuple[str, LeaderInbox]],
                 clock: Callable[[], tuple[float, int]], period: float) -> None:
        self.clock, self.period = clock, period
        self._last = -math.inf  # run time (s) of the previous drain
        self.subscribers = [
            (box, session.declare_subscriber(key, zenoh.handlers.RingChannel(RING)))
            for key, box in boxes
        ]

    def drain(self) -> int:
        """Hand the waiting samples to their inboxes, oldest first, at most :data:`RING` per
        leader; returns how many. Raises what Zenoh raises for a closed session."""
        n = 0
        now, wall = self.clock()
        earliest = max(self._last - self.period, now - STAMP_WINDOW_NS / 1e9)
        for box, sub in self.subscribers:
            for _ in range(RING):
                sample = sub.try_recv()
                if sample is None:
                    break
                box.on_payload(sample.payload.to_bytes(), arrival(sample, now, wall, earliest))
                n += 1
        self._last = now
        return n
