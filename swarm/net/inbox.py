"""A follower's inbox for one leader: validated, impaired, newest-first leader data.

The Zenoh callback thread only decodes, validates and hands the sample to the link's
impairment queue (:class:`swarm.net.impairment.Impairment`); the robot's loop pulls what is
due each tick. Nothing here sleeps in a Zenoh callback, and nothing here imports Zenoh: the
simulator feeds the same inbox with :meth:`LeaderInbox.offer_state` on simulated time.
"""

from __future__ import annotations

import threading
from typing import NamedTuple

from swarm.net.impairment import Impairment
from swarm.net.messages import LinkStats, SequenceGuard, State, WireError, decode_state


class Received(NamedTuple):
    """A leader state as it arrived: the message and its receive time (run time, s)."""

    state: State
    received: float


class LeaderInbox:
    """Everything a follower knows of one leader's data stream and liveliness."""

    def __init__(self, formation: str, leader: str, impairment: Impairment, clock) -> None:
        self.formation, self.leader = formation, leader
        self.impairment, self.clock = impairment, clock
        self._guard = SequenceGuard()
        self._lock = threading.Lock()
        self.received = 0
        self.rejected = 0
        self.last_reject: str = ""
        self.newest: Received | None = None
        self.delivered = 0
        self.alive: bool | None = None  # None: no liveliness news yet

    # -- network thread ------------------------------------------------------------------
    def on_payload(self, payload: bytes) -> None:
        """Zenoh callback: validate, then offer to the impairment queue. Never raises."""
        now = self.clock.now()
        try:
            msg = decode_state(payload, self.formation, self.leader)
        except WireError as exc:
            with self._lock:
                self.rejected += 1
                self.last_reject = str(exc)[:200]
            return
        with self._lock:
            if not self._guard.admit(msg.seq):
                self.rejected += 1
                self.last_reject = f"sequence {msg.seq} does not advance"
                return
            self.received += 1
        self.impairment.offer(Received(msg, now), now)

    def offer_state(self, msg: State, now: float) -> None:
        """Hand over an already validated state (the in-process simulator's path)."""
        with self._lock:
            if not self._guard.admit(msg.seq):
                self.rejected += 1
                return
            self.received += 1
        self.impairment.offer(Received(msg, now), now)

    def on_liveliness(self, alive: bool) -> None:
        """Liveliness callback: the leader's token appeared (True) or went away (False).

        A leader that comes back after going away is a restarted process: its sequence
        numbers start again, so the guard and the newest sample are reset.
        """
        if alive and self.alive is False:
            with self._lock:
                self._guard = SequenceGuard()
                self.newest = None
        self.alive = alive

    # -- robot loop ------------------------------------------------------------------------
    def pull(self, now: float) -> Received | None:
        """Take what is due at run time ``now``; return the newest sample delivered so far."""
        for item in self.impairment.due(now):
            self.delivered += 1
            if self.newest is None or item.state.seq > self.newest.state.seq:
                self.newest = item
        return self.newest

    def stats(self, now: float) -> LinkStats:
        """Link statistics at run time ``now`` (for telemetry)."""
        n = self.newest
        return LinkStats(
            received=self.received, rejected=self.rejected, dropped=self.impairment.dropped,
            delivered=self.delivered, age=None if n is None else now - n.state.t,
            latency=None if n is None else n.received - n.state.t,
            seq=None if n is None else n.state.seq,
        )
