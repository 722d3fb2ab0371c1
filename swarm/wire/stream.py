"""One leader's stream as its follower sees it: which states under its name are the robot.

No credential tells a true state from a false one, but physics does: a robot cannot move faster
than its limits, so each state must continue the last accepted one by its motion over the
receiver's own measure of the time since that one came (:meth:`Arrival.since`: since it
arrived, or since its stamp if that is earlier; :meth:`Bounds.continuity`). A stamp ahead of
its time buys no distance, and a state that arrives late, as a partition's backlog does, is
judged over the time it really spans. Nothing
from outside lifts that check: not a liveliness token going and coming back, not a gap, not a
restart (:class:`swarm.wire.inbox.LeaderInbox` resets nothing on liveliness news).

A state that does not continue the stream is refused. Refused states that continue one another
(each one the next sequence number after the last, and a consistent successor of it by its
motion) form a *run*, a rival stream, once there are :data:`RUN` of them (a lone refused state, the
commonest forgery, is only counted):

- while the accepted stream is still arriving, a run of :data:`RIVAL` states or more means two
  senders claim the name: the leader is **contested** (followers brake);
- once the accepted stream has gone quiet (nothing accepted for :data:`QUIET` s), any run means
  the stream came back away from where it was predicted: the leader is on **probation**
  (followers brake);
- a run of :data:`PROBATION_STATES` states over at least :data:`PROBATION_TIME` s of the
  receiver's time becomes the stream, if it began where the robot could be: within reach of
  the last accepted state at its speed bound over the silence between them
  (:meth:`Bounds.reachable`), or at the robot's configured pose with fresh sequence numbers (a
  restarted robot: it starts again at rest from its configured pose). A run that began where
  no robot within its limits could be is never taken: a stream that jumps is not a robot. If
  the old stream was still arriving when the run took over, the leader stays contested for
  :data:`CONTEST_HOLD` s.

A second, different state under a sequence number already accepted is proof of two senders
(a robot never sends two): the leader is contested for :data:`CONTEST_HOLD` s, whichever came
first, so a forger that slips its own velocities in under the real poses is braked on.

Every refusal is the caller's to count; :attr:`LeaderStream.probations` counts the times the
stream came back away from its prediction, :attr:`LeaderStream.resumed` the runs taken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.wire.bounds import HORIZON, JUMP, Bounds
from swarm.wire.messages import State
from swarm.wire.sequence import SLACK
from swarm.wire.status import Status

RUN = 2  # refused states in a row, each continuing the last, that make a run
RIVAL = 3  # ...and a run's length, beside a live stream, that contests it
QUIET = 0.1  # s without an accepted state after which a run is a stream coming back
PROBATION_STATES = 10  # consistent states a run needs to become the stream...
PROBATION_TIME = 1.0  # ...over at least this much of the receiver's time (s)
RUN_GAP = 0.5  # s: a run whose last state is older than this is over
CONTEST_HOLD = 1.0  # s of receiver time a takeover beside a live stream keeps it contested
COPIES = 64  # accepted states remembered, so that their copies are known as copies


@dataclass(frozen=True)
class Arrival:
    """A state and when it arrived (receiver's run time, s)."""

    state: State
    at: float

    def since(self, now: float) -> float:
        """The receiver's time (s) from this state to ``now``: from its arrival, or from its
        stamp if that is earlier (it was sent before it arrived: a backlog). Never from a
        stamp ahead of its arrival, which would shrink the time a robot had to move."""
        return now - min(self.at, self.state.t)


@dataclass
class _Run:
    base: Arrival  # the accepted state it is a rival of
    first: Arrival
    last: Arrival
    count: int = 1


class LeaderStream:
    """The accepted stream of one leader, its rival run if any, and what they say.

    Parameters
    ----------
    bounds : Bounds
        The formation's bounds (rate, offset, the leader's speed bounds).
    origin : State, optional
        The leader's configured pose at rest before the run (sequence number ``-1``): its
        first state must continue it like any other. Without it the first state is taken.
    """

    def __init__(self, bounds: Bounds, origin: State | None = None) -> None:
        self.bounds = bounds
        self.origin = origin
        self.head: Arrival | None = None if origin is None else Arrival(origin, origin.t)
        self.run: _Run | None = None
        self.generation = 0
        self.probations = 0
        self.resumed = 0
        self.contested_until = -math.inf  # receiver run time (s)
        self._copies: dict[int, int] = {}

    def offer(self, msg: State, at: float, digest: int) -> str | None:
        """Offer ``msg``, arrived at ``at`` (s): None if it is now the stream's newest state,
        else why it was refused."""
        head = self.head
        if head is None:
            self._take(msg, at, digest)
            return None
        prior = self._copies.get(msg.seq)
        if prior == digest:
            return f"a copy of accepted state {msg.seq}"
        if prior is not None:  # one number, two states: two senders, whichever was first
            self.contested_until = max(self.contested_until, at + CONTEST_HOLD)
            return f"a second state under accepted sequence number {msg.seq}: two senders"
        why = self.bounds.continuity(head.state, msg, head.since(at))
        if why is None:
            self._take(msg, at, digest)
            return None
        return self._rival(Arrival(msg, at), digest, why)

    def _take(self, msg: State, at: float, digest: int) -> None:
        self.head = Arrival(msg, at)
        self._copies[msg.seq] = digest
        if len(self._copies) > COPIES:
            del self._copies[next(iter(self._copies))]

    def _rival(self, new: Arrival, digest: int, why: str) -> str | None:
        run = self.run
        if run is not None and (
                new.state.seq != run.last.state.seq + 1 or new.at - run.last.at > RUN_GAP
                or self.bounds.continuity(run.last.state, new.state,
                                          run.last.since(new.at)) is not None):
            run = None
        if run is None:
            assert self.head is not None
            run = self.run = _Run(self.head, new, new)
        else:
            run.last, run.count = new, run.count + 1
            if run.count == RUN and run.first.at - run.base.at > QUIET:
                self.probations += 1
        if run.count < PROBATION_STATES or new.at - run.first.at < PROBATION_TIME:
            on_probation = run.count >= RUN and run.base.at < run.first.at - QUIET
            return f"{why} (on probation)" if on_probation else why
        start = self._start_problem(run)
        if start is not None:
            # Judged again from where it is now, a probation later: the time since the last
            # accepted state grows, and a robot silent long enough may have got there after
            # all (its count stands, so a rival beside the stream stays a contest).
            run.first = run.last
            return f"{why}; its stream began {start}"
        assert self.head is not None
        if self.head.at >= run.first.at:  # the old stream went on beside it: two senders
            self.contested_until = new.at + CONTEST_HOLD
        self.run = None
        self.generation += 1
        self.resumed += 1
        self._copies.clear()
        self._take(new.state, new.at, digest)
        return None

    def _start_problem(self, run: _Run) -> str | None:
        """Why the run cannot be the robot (where it began), or None."""
        first = run.first.state
        why = self.bounds.reachable(run.base.state, first, run.base.since(run.first.at))
        if why is None or self.origin is None:
            return why
        if self.head is not None and self.head.at >= run.first.at - QUIET:
            return why  # the stream went on beside it: no restart, whatever it claims
        speed, _ = self.bounds.reach(first.robot)
        o = self.origin
        rate = self.bounds.rate or math.inf
        if (first.seq <= HORIZON * rate + SLACK
                and math.hypot(first.x - o.x, first.y - o.y) <= JUMP + speed * HORIZON):
            return None  # a restart: fresh numbers, from its configured pose
        return why

    def trouble(self, now: float) -> Status | None:
        """Contested or on probation at receiver time ``now`` (s), or None."""
        if now < self.contested_until:
            return Status.CONTESTED
        run, head = self.run, self.head
        if run is None or head is None or now - run.last.at > RUN_GAP:
            return None
        if head.at >= run.first.at:
            return Status.CONTESTED if run.count >= RIVAL else None
        if now - head.at > QUIET and run.count >= RUN:
            return Status.PROBATION
        return None
