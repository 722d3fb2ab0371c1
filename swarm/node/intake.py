"""A robot's intake: its leaders' samples wait in Zenoh until the robot's tick drains them.

Each leader's state subscriber keeps what arrives in a Zenoh ring channel (:data:`RING`
samples, the oldest dropped first); the robot's loop drains every ring at the top of its tick
and hands each payload to its :class:`~swarm.wire.inbox.LeaderInbox` with the sample's
arrival time. No Python runs on Zenoh's thread per sample. A callback per sample had cost
about a fifth of a robot process's CPU (a switch into the interpreter on Zenoh's thread, cold,
for each of an ``l-l`` follower's 200 samples a second; docs/benchmarks.md, session 10), and
it let a flood on a leader's key run Python as fast as the flood came; a drain does at most
:data:`RING` payloads per leader per tick.

The arrival time is the router's timestamp of the sample (the router stamps what it routes),
taken back to the robot's run clock (:func:`arrival`), so the latency part of the age of
leader data at use (:class:`~swarm.wire.messages.LinkStats`) and the emulated delay of an
impaired link still count from when the sample reached the router and not from the tick that
found it. A sample without a credible stamp (no router on the path, a stamp from the future or
more than :data:`STAMP_WINDOW` s old) counts as arriving when it is drained.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable

import zenoh

from swarm.wire.inbox import LeaderInbox

RING = 256  # samples per leader: 2.5 s of a 100 Hz leader, or a 25 kHz flood's share of a tick
STAMP_WINDOW = 30.0  # s: a router stamp older than this is not believed (as in the recorder)


def arrival(sample: zenoh.Sample, now: float, wall_ns: int) -> float:
    """When ``sample`` arrived, in run time (s), given the run time ``now`` and the wall clock
    ``wall_ns`` (ns since the Unix epoch) read together.

    The router's stamp is a wall-clock instant; its age on this machine's wall clock is taken
    off ``now``, so the run clock's own origin (monotonic) never meets the wall clock's.
    """
    ts = sample.timestamp
    if ts is None:
        return now
    age = (wall_ns - ts.get_time_as_ntp64().as_nanos()) / 1e9
    return now - age if 0.0 <= age <= STAMP_WINDOW else now


class Intake:
    """The state subscribers of a robot's leaders, drained by its loop.

    Parameters
    ----------
    session : zenoh.Session
        The robot's session.
    boxes : iterable of (key, LeaderInbox)
        Each leader's state key and the inbox its samples go to.
    now : callable
        The run clock (s).
    """

    def __init__(self, session: zenoh.Session, boxes: Iterable[tuple[str, LeaderInbox]],
                 now: Callable[[], float]) -> None:
        self.now = now
        self.subscribers = [
            (box, session.declare_subscriber(key, zenoh.handlers.RingChannel(RING)))
            for key, box in boxes
        ]

    def drain(self) -> int:
        """Hand every waiting sample to its inbox, oldest first; returns how many."""
        n = 0
        for box, sub in self.subscribers:
            now, wall = self.now(), time.time_ns()
            while (sample := sub.try_recv()) is not None:
                box.on_payload(sample.payload.to_bytes(), arrival(sample, now, wall))
                n += 1
        return n
