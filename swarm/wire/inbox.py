"""A follower's inbox for one leader: validated, impaired, newest-first leader data.

The robot's loop hands it each payload as it drains its subscriber, with the sample's arrival
time (:meth:`LeaderInbox.on_payload`: decode, validate, offer to the link's impairment queue,
:class:`swarm.wire.impairment.Impairment`), then pulls what is due. Nothing here blocks, and
nothing here imports Zenoh: the simulator feeds the same inbox with
:meth:`LeaderInbox.offer_state` on simulated time. Liveliness news comes from Zenoh's thread
(:meth:`LeaderInbox.on_liveliness`), hence the lock.

Validation is in three steps, each refusal counted in :attr:`LeaderInbox.rejected` with its
reason in :attr:`LeaderInbox.last_reject`, never raised: the payload's form
(:func:`swarm.wire.messages.decode_state`), its plausibility at the receiver's run time
(:class:`swarm.wire.bounds.Bounds`), and its place in the leader's stream, judged by its
motion over the receiver's own arrival times (:class:`swarm.wire.stream.LeaderStream`, which
puts a stream that comes back away from its prediction on probation, and also recovers a
stream that someone else's sample locked out). Liveliness news never lifts that judgment: a
token that goes and comes back is anyone's to declare who holds the robot's credentials.
"""

from __future__ import annotations

import math
import threading
from typing import NamedTuple

from swarm.wire.bounds import Bounds
from swarm.wire.impairment import Impairment
from swarm.wire.messages import LinkStats, State, WireError, decode_state
from swarm.wire.sequence import SequenceGuard
from swarm.wire.status import Status
from swarm.wire.stream import LeaderStream

REASON_MAX = 200  # characters of the last refusal kept for the status display


class Received(NamedTuple):
    """A leader state as it arrived: the message, its arrival time (run time, s: on the
    network path the router's stamp, :mod:`swarm.node.intake`), the guard's generation it
    belongs to, and (once the impairment queue let it go) its release time (run time, s; the
    arrival plus the injected delay)."""

    state: State
    received: float
    generation: int = 0
    released: float | None = None


class LeaderInbox:
    """Everything a follower knows of one leader's data stream and liveliness.

    Parameters
    ----------
    formation, leader : str
        Whose data this inbox takes (the key it is subscribed to).
    impairment : Impairment
        The emulated link the data goes through.
    clock : object
        Anything with ``now()`` in run time (s).
    bounds : Bounds, optional
        Plausibility bounds for :meth:`on_payload` (the network path); the formation's rate
        also bounds the leader's sequence jumps. Without them only the form and the sequence
        are checked.
    origin : (float, float, float), optional
        The leader's configured pose (m, m, rad), where it is at rest before the run: its
        first state must continue it (with ``bounds`` only).
    """

    def __init__(self, formation: str, leader: str, impairment: Impairment, clock,
                 bounds: Bounds | None = None,
                 origin: tuple[float, float, float] | None = None) -> None:
        self.formation, self.leader = formation, leader
        self.impairment, self.clock = impairment, clock
        self.bounds = bounds
        dt = 1.0 / bounds.rate if bounds is not None and bounds.rate else None
        self._guard = SequenceGuard(dt)  # without bounds, and the simulator's trusted path
        self._stream: LeaderStream | None = None
        if bounds is not None:
            rest = None if origin is None else State(formation, leader, -1, -(dt or 0.0),
                                                      *origin, 0.0, 0.0)
            self._stream = LeaderStream(bounds, rest)
        self._lock = threading.Lock()
        self.received = 0
        self.rejected = 0
        self.last_reject: str = ""
        self.newest: Received | None = None
        self.delivered = 0
        self.alive: bool | None = None  # None: no liveliness news yet
        self.lost_at = -math.inf  # run time (s) the leader's token last went away

    # -- arrivals: payloads from the loop's drain, liveliness from Zenoh's thread ----------
    def _refuse(self, why: str) -> None:
        with self._lock:
            self.rejected += 1
            self.last_reject = why[:REASON_MAX]

    def on_payload(self, payload: bytes, received: float | None = None) -> None:
        """Take one payload from the network: validate it, then offer it to the impairment
        queue. Never raises.

        ``received`` (run time, s) is when the sample arrived, if it waited before being
        handed over (the robot drains its subscribers at each tick: the router's stamp,
        :func:`swarm.node.intake.arrival`); now by default, and never later than now. The
        plausibility checks are made at now; the arrival is what the link's latency and its
        emulated delay count from.
        """
        try:
            now = self.clock.now()
            if not math.isfinite(now):  # no run yet: no robot publishes before its start
                self._refuse("state before the run's start")
                return
            arrived = now if received is None or not received < now else received
            try:
                msg = decode_state(payload, self.formation, self.leader)
            except WireError as exc:
                self._refuse(str(exc))
                return
            why = None if self.bounds is None else self.bounds.state(msg, now)
            if why is not None:
                self._refuse(why)
                return
            with self._lock:
                if self._stream is not None:
                    why = self._stream.offer(msg, arrived, hash(msg))
                elif not self._guard.admit(msg.seq, msg.t, hash(msg)):
                    why = f"sequence {msg.seq} at t = {msg.t:.3f} s does not follow"
                if why is None:
                    self.received += 1
                    generation = self.generation
            if why is not None:
                self._refuse(why)
                return
            self.impairment.offer(Received(msg, arrived, generation), arrived)
        except Exception as exc:  # noqa: BLE001 - raising would kill nothing but lose the
            # sample silently; count it like any other refusal.
            self._refuse(f"inbox error: {type(exc).__name__}: {exc}")

    def offer_state(self, msg: State, now: float) -> None:
        """Hand over an already validated state (the in-process simulator's path)."""
        with self._lock:
            # No digest: the simulator's states are never copied or forged.
            if not self._guard.admit(msg.seq, msg.t):
                self.rejected += 1
                return
            self.received += 1
            generation = self._guard.generation
        self.impairment.offer(Received(msg, now, generation), now)

    def on_liveliness(self, alive: bool) -> None:
        """Liveliness callback: the leader's token appeared (True) or went away (False).

        News only: a token proves no more than that someone holds the robot's credentials.
        A restarted leader (fresh sequence numbers, back at its configured pose) is taken
        again through probation like any stream that comes back away from its prediction.
        Its going away is remembered (:attr:`lost_at`): what arrived before it is the data of
        a robot that went, however soon a token comes back.
        """
        if not alive:
            now = self.clock.now()
            if math.isfinite(now):
                self.lost_at = now
        self.alive = alive

    def from_before_loss(self, item: Received) -> bool:
        """Whether ``item`` arrived before (or as) the leader's token last went away."""
        return item.received <= self.lost_at

    @property
    def generation(self) -> int:
        """Bumped whenever another stream replaces the one followed (on either path)."""
        return self._guard.generation + (0 if self._stream is None else self._stream.generation)

    # -- robot loop ------------------------------------------------------------------------
    def pull(self, now: float) -> Received | None:
        """Take what is due at run time ``now``; return the newest sample delivered so far.

        "Newest" is by sequence number within the guard's current generation: a sample of a
        stream the guard has since abandoned (a forger's, or a restarted leader's old one)
        never hides the current stream's samples.
        """
        current = self.generation
        if self.newest is not None and self.newest.generation < current:
            self.newest = None
        for at, item in self.impairment.due_timed(now):
            self.delivered += 1
            if item.generation < current:
                continue
            if self.newest is None or item.state.seq > self.newest.state.seq:
                self.newest = item._replace(released=at)
        return self.newest

    def trouble(self, now: float) -> Status | None:
        """``contested`` (two streams claim this leader's name) or ``probation`` (its stream
        came back away from where it was predicted) at run time ``now``, or None: with either,
        its data is not trusted."""
        if self._guard.contested(now):  # the sequence-only paths
            return Status.CONTESTED
        if self._stream is None:
            return None
        with self._lock:
            return self._stream.trouble(now)

    def stats(self, now: float) -> LinkStats:
        """Link statistics at run time ``now`` (for telemetry): the age of the newest sample
        and its parts, ``age = latency + queueing + phase`` (see
        :class:`~swarm.wire.messages.LinkStats`)."""
        n = self.newest
        s = self._stream
        counts = dict(received=self.received, rejected=self.rejected,
                      dropped=self.impairment.dropped, delivered=self.delivered,
                      probations=0 if s is None else s.probations,
                      resumed=0 if s is None else s.resumed)
        if n is None:
            return LinkStats(**counts)
        released = n.received if n.released is None else n.released
        return LinkStats(
            **counts, age=now - n.state.t, latency=n.received - n.state.t,
            seq=n.state.seq, queueing=released - n.received, phase=now - released,
        )
