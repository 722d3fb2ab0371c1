"""Plausibility of a well-formed message: what a receiver accepts as physically meaningful.

:mod:`swarm.wire.messages` checks a payload's form (schema, finite numbers, sizes). A message
can have the right form and still be impossible, and one impossible message, if believed, would
be enough to kill a process or lock a robot out (a stamp of ``-1e308`` s, an epoch a year away).
This module states the bounds every receiver applies (robots, the recorder, robots waiting for
the start); a message outside them is refused and counted, never raised.

Bounds, with ``now`` the receiver's run time (s since the run's epoch, its own clock):

- a stamp ``t`` lies in ``[now - PAST, now + FUTURE]``: data older than ``PAST`` is of no use
  to a controller (``stale_after`` is far shorter), and ``FUTURE`` is the clock offset between
  machines that a deployment may have (see docs/security.md);
- a state's sequence number is at most ``t * rate + SLACK`` (it counts ticks, one per period
  from ``t = 0``; :mod:`swarm.wire.sequence` bounds the jumps between samples);
- positions within :data:`POSITION` m of the origin; speeds within the robot's own
  ``[robots.limits]`` (a follower publishes its saturated inputs), a leader's within its
  profile's, or within :data:`SPEED` m/s and :data:`TURN` rad/s when the robot has none (no
  differential-drive robot goes faster);
- a state continues the robot's last one by its motion over the receiver's own measure of the
  time between them (:meth:`Bounds.continuity`, its freedom capped at :data:`HORIZON`): a
  forged pose metres away from where the robot can be is refused, however plausible its
  stamp, and a stamp ahead of its time buys nothing (:mod:`swarm.wire.stream` keeps the
  stream);
- a start epoch lies in ``[wall - EPOCH_PAST, wall + EPOCH_FUTURE]`` of the receiver's wall
  clock: a run starts within seconds of its start signal, so a forged epoch can delay a run by
  ``EPOCH_FUTURE`` at most, never freeze it or end it at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from swarm.model.angles import wrap
from swarm.model.unicycle import Pose, step
from swarm.wire.messages import State, Telemetry
from swarm.wire.sequence import SLACK, follows

if TYPE_CHECKING:
    from swarm.config import Config

PAST = 5.0  # s
FUTURE = 0.5  # s
EPOCH_PAST = 5.0  # s
EPOCH_FUTURE = 10.0  # s
POSITION = 1e5  # m
SPEED = 100.0  # m/s
TURN = 1000.0  # rad/s
NUMBER = 1e6  # bound of telemetry's errors, estimates and inputs (m, rad, m/s, rad/s)
LATEST_STAMP = 1e7  # s (115 days): a stamp beyond is implausible even with no clock to compare
JUMP = 0.01  # m and rad: rounding and clock jitter of one robot's own consecutive states
HORIZON = 1.0  # s: the longest span whose motion a state may claim (a longer silence, no more)
LATENESS = 0.25  # s: how much more than the receiver has seen go by a pair of stamps may span


def _ceiling(limit: float, default: float) -> float:
    # A robot's own saturated inputs are exactly at its limit: allow rounding.
    return limit * (1 + 1e-9) + 1e-12 if math.isfinite(limit) else default


@dataclass(frozen=True)
class Bounds:
    """The bounds a receiver applies to a formation's messages.

    Parameters
    ----------
    rate : float, optional
        The formation's control rate (Hz). Without it (a recorder given no config), sequence
        numbers are not checked against stamps.
    speeds : dict of str to (float, float)
        Per robot id, the largest ``|v|`` (m/s) and ``|omega|`` (rad/s) accepted; robots not
        listed get ``(SPEED, TURN)``.
    """

    rate: float | None = None
    speeds: dict[str, tuple[float, float]] = field(default_factory=dict)
    past: float = PAST
    future: float = FUTURE

    d: float = 0.0

    @classmethod
    def from_config(cls, config: Config) -> Bounds:
        """Bounds of ``config``'s formation: its rate, offset, and each robot's speeds (its
        limits; a leader's profile)."""
        speeds = {}
        for r in config.robots:
            if r.leader is not None:
                speeds[r.id] = _profile_bound(r, config.duration)
            elif r.limits is not None:
                speeds[r.id] = (_ceiling(r.limits.v_max, SPEED),
                                _ceiling(r.limits.omega_max, TURN))
            else:
                speeds[r.id] = (SPEED, TURN)
        return cls(rate=config.rate, speeds=speeds, d=config.d)

    def reach(self, robot: str) -> tuple[float, float]:
        """The fastest ``robot``'s reference point moves (m/s: ``v + d omega`` at its bounds)
        and turns (rad/s)."""
        v_max, w_max = self.speeds.get(robot, (SPEED, TURN))
        return v_max + self.d * w_max, w_max

    def continuity(self, prev: State, msg: State, waited: float) -> str | None:
        """Why ``msg`` cannot follow ``prev`` of the same robot, or None; ``waited`` (s) is the
        receiver's own measure of the time from ``prev`` to ``msg``'s arrival (from ``prev``'s
        arrival, or its stamp if earlier: :meth:`swarm.wire.stream.Arrival.since`).

        The time the pair may span is the sender's (``msg.t - prev.t``) but at most the
        receiver's ``waited`` plus :data:`LATENESS`: a stamp ahead of its time buys no
        distance, while a late state (a backlog after a partition) spans what it claims as
        long as the receiver's clock has seen that much time go by. Over that span:

        - the robot's reference point moves at most its speed bound (``v + d omega``);
        - it holds the inputs it reported for the first period (:mod:`swarm.node.robot`),
          but for the time its next tick took before its stamp (up to half a period), so one
          period later its pose is nearly the last stepped with them; over a longer
          span it can be away from that prediction by at most its speed bound plus the speed
          it claimed, times the span beyond one period but within :data:`HORIZON` (and so
          for its heading): after a long silence a robot is believed where its last state's
          velocities put it, give or take what a second of motion allows, never "anywhere it
          could have gone".
        """
        dt = 1.0 / self.rate if self.rate else None
        if not follows(prev.seq, prev.t, msg.seq, msg.t, dt):
            return (f"sequence {msg.seq} at t = {msg.t:.3f} s does not follow {prev.seq} at "
                    f"t = {prev.t:.3f} s")
        span = min(msg.t - prev.t, max(waited, 0.0) + LATENESS)
        speed, w_max = self.reach(msg.robot)
        moved = math.hypot(msg.x - prev.x, msg.y - prev.y)
        if moved > JUMP + speed * span:
            return (f"moved {moved:.3g} m in {span:.3g} s ({waited:.3g} s since the last): "
                    f"faster than {speed:.3g} m/s")
        # Half a period less than the span, not a whole one: the robot applies its new inputs
        # at its tick and stamps its state once the tick is done, so the last inputs held for
        # the tick's own time (a busy machine makes it milliseconds) before they changed.
        extra = max(0.0, min(span, HORIZON) - (dt or 0.0) / 2)
        x, y, th = step(Pose(prev.x, prev.y, prev.theta), prev.v, prev.omega, msg.t - prev.t,
                        self.d)
        off = math.hypot(msg.x - x, msg.y - y)
        allowed = JUMP + (speed + abs(prev.v) + self.d * abs(prev.omega)) * extra
        if off > allowed:
            return (f"pose {off:.3g} m from where its last state's velocities put it "
                    f"{msg.t - prev.t:.3g} s later (at most {allowed:.3g} m)")
        turn = abs(wrap(msg.theta - th))
        if turn > JUMP + (w_max + abs(prev.omega)) * extra:
            return f"heading {turn:.3g} rad from where its last state's velocities put it"
        return None

    def reachable(self, prev: State, msg: State, waited: float) -> str | None:
        """Why ``msg`` is where ``prev``'s robot cannot have got in ``waited`` s of the
        receiver's time since ``prev`` came (at its speed bound, uncapped), or None."""
        speed, _ = self.reach(msg.robot)
        moved = math.hypot(msg.x - prev.x, msg.y - prev.y)
        allowed = JUMP + speed * (max(waited, 0.0) + LATENESS)
        if moved > allowed:
            return f"{moved:.3g} m from its last accepted pose, {allowed:.3g} m reachable"
        return None

    def stamp(self, t: float, now: float | None) -> str | None:
        """Why the stamp ``t`` (s) is implausible at run time ``now`` (None: unknown), or None."""
        if now is None or not math.isfinite(now):
            if not -self.future <= t <= LATEST_STAMP:
                return f"stamp t = {t:.6g} s outside [{-self.future:g}, {LATEST_STAMP:g}] s"
            return None
        if t < now - self.past:
            return f"stamp t = {t:.6g} s is more than {self.past:g} s old (now {now:.3f} s)"
        if t > now + self.future:
            return f"stamp t = {t:.6g} s is more than {self.future:g} s ahead (now {now:.3f} s)"
        return None

    def _timing(self, seq: int, t: float, now: float | None) -> str | None:
        why = self.stamp(t, now)
        if why is None and self.rate is not None and seq > max(t, 0.0) * self.rate + SLACK:
            why = f"sequence {seq} is impossible at t = {t:.3f} s and {self.rate:g} Hz"
        return why

    def state(self, msg: State, now: float | None) -> str | None:
        """Why the state ``msg`` is implausible at run time ``now``, or None if it is not."""
        why = self._timing(msg.seq, msg.t, now)
        if why is not None:
            return why
        if abs(msg.x) > POSITION or abs(msg.y) > POSITION:
            return f"position ({msg.x:.6g}, {msg.y:.6g}) m beyond {POSITION:g} m"
        if not -math.pi - 1e-9 <= msg.theta <= math.pi + 1e-9:
            return f"heading {msg.theta:.6g} rad outside [-pi, pi]"
        v_max, w_max = self.speeds.get(msg.robot, (SPEED, TURN))
        if abs(msg.v) > v_max:
            return f"speed v = {msg.v:.6g} m/s beyond {v_max:g} m/s"
        if abs(msg.omega) > w_max:
            return f"turn rate omega = {msg.omega:.6g} rad/s beyond {w_max:g} rad/s"
        return None

    def telemetry(self, msg: Telemetry, now: float | None) -> str | None:
        """Why the telemetry ``msg`` is implausible at run time ``now``, or None."""
        why = self._timing(msg.seq, msg.t, now)
        if why is not None:
            return why
        for name in ("errors", "estimate", "command", "applied"):
            value = getattr(msg, name)
            if value is not None and any(abs(x) > NUMBER for x in value):
                return f"{name} {value!r} beyond {NUMBER:g}"
        return None


def _profile_bound(robot, duration: float) -> tuple[float, float]:
    """A leader's largest ``|v|`` and ``|omega|`` over its profile (10 % and a little more),
    sampled to twice the run (a run given a longer duration), else to the run, else none."""
    profile = robot.profile()
    for end in (2.0 * duration + 10.0, duration):
        try:
            v, w = profile.arrays(np.linspace(0.0, end, 20_001))
        except Exception:  # noqa: BLE001 - the profile overflows that far: try the run alone
            continue
        return (1.1 * float(np.max(np.abs(v))) + 0.05, 1.1 * float(np.max(np.abs(w))) + 0.05)
    return SPEED, TURN


def epoch_problem(epoch: float, wall: float) -> str | None:
    """Why a start ``epoch`` (Unix s) is implausible at wall-clock time ``wall``, or None."""
    if not math.isfinite(epoch) or not wall - EPOCH_PAST <= epoch <= wall + EPOCH_FUTURE:
        return (f"epoch {epoch!r} is not within [-{EPOCH_PAST:g}, +{EPOCH_FUTURE:g}] s of "
                f"this machine's clock ({wall:.3f})")
    return None
