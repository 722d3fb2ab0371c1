"""What a robot does at one tick, given its role: the same code in the robot process and in
the simulator.

A :class:`LeaderRole` evaluates its profile. A :class:`FollowerRole` pulls the newest
delivered sample of each leader from its inboxes (:class:`swarm.wire.inbox.LeaderInbox`, which
apply the link's latency, jitter and loss), decides whether the data is usable, predicts each
leader forward to now (unless the link says ``predict = false``) and calls its brain
(:mod:`swarm.agent.follower`); with no usable data it brakes to a stop within its limits.
Nothing here touches the network or a clock: callers pass the run time ``t``.

A tick that fails (an exception anywhere in the law, the estimator or the prediction, or, in
the robot process, inputs that are not finite numbers) is a *fault*: the robot brakes as if
its data were stale, the fault is counted and shown as status ``fault``, and the next tick
tries again. No input a message can carry makes a tick raise out of a role.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from swarm import config as cfg
from swarm.agent import rule
from swarm.agent.brain import build_follower
from swarm.agent.follower import Command, LeaderView
from swarm.control.saturation import brake as brake_inputs
from swarm.model.unicycle import Pose
from swarm.wire.bounds import Bounds
from swarm.wire.impairment import Impairment, link_rng
from swarm.wire.inbox import LeaderInbox
from swarm.wire.messages import Telemetry
from swarm.wire.status import CODE, STATUSES, Status

__all__ = ["Decision", "FollowerRole", "LeaderRole", "brake", "telemetry"]

LOST = CODE[Status.LOST]


class Decision(NamedTuple):
    """A role's output at one tick: inputs (m/s, rad/s), the brain's command if it ran, status
    and the leader it concerns (``stale``, ``lost``, ``contested``, ``probation``; else
    ``None``)."""

    u: tuple[float, float]
    command: Command | None
    status: Status
    leader: str | None = None


def brake(u: tuple[float, float], limits: cfg.Limits, dt: float) -> tuple[float, float]:
    """Inputs one period ``dt`` (s) closer to standstill at the braking decelerations."""
    return brake_inputs(u[0], u[1], limits.brake_decel, limits.brake_alpha, dt)


class _Braking:
    """What every role does when it cannot decide: brake from its last inputs, count it."""

    robot: cfg.Robot
    dt: float
    u: tuple[float, float]
    faults: int
    last_fault: str

    def braked(self, status: Status, leader: str | None = None) -> Decision:
        """Inputs one period closer to standstill, with ``status`` (about ``leader``) saying
        why."""
        self.u = brake(self.u, self.robot.limits or cfg.DEFAULT_LIMITS, self.dt)
        return Decision(self.u, None, status, leader)

    def fault(self, why: str) -> Decision:
        """A failed tick: count it, keep ``why``, brake."""
        self.faults += 1
        self.last_fault = why[:200]
        return self.braked(Status.FAULT)


class LeaderRole(_Braking):
    """A leader: inputs from its profile of ``t``; a profile that fails brakes the robot."""

    def __init__(self, robot: cfg.Robot, dt: float, profile=None) -> None:
        self.robot, self.dt = robot, dt
        self.profile = profile or robot.profile()  # anything called with t: (v, omega)
        self.u = (0.0, 0.0)
        self.faults, self.last_fault = 0, ""

    def tick(self, t: float, pose: Pose) -> Decision:
        try:
            self.u = self.profile(t)
        except Exception as exc:  # noqa: BLE001 - a profile that fails must not stop the robot
            return self.fault(f"profile at t = {t:.3f} s: {type(exc).__name__}: {exc}")
        return Decision(self.u, None, Status.OK)


class FollowerRole(_Braking):
    """A follower: its brain, one inbox per leader, its link and limit settings.

    Parameters
    ----------
    config : Config
        The formation (seed, offset ``d``, control period).
    robot : Robot
        This follower.
    clock : object
        Anything with ``now()`` in run time (s): the inboxes stamp arrivals with it.
    """

    def __init__(self, config: cfg.Config, robot: cfg.Robot, clock) -> None:
        index = [r.id for r in config.robots].index(robot.id)
        self.robot, self.dt, self.d = robot, config.dt, config.d
        self.brain = build_follower(config, robot)
        bounds = Bounds.from_config(config)
        self.inboxes = [
            LeaderInbox(config.name, lid, Impairment.from_link(robot.link,
                                                               link_rng(config.seed, index, j)),
                        clock, bounds, config.robot(lid).pose)
            for j, lid in enumerate(config.leaders_of(robot))
        ]
        self.u = (0.0, 0.0)
        self.faults, self.last_fault = 0, ""

    def _views(self, t: float) -> tuple[list[LeaderView], int, str | None]:
        """The leaders as seen now, the status code of the first trouble with them
        (:func:`swarm.agent.rule.trouble`) and the leader it concerns."""
        views, code, leader = [], rule.OK, None
        link = self.robot.link
        for box in self.inboxes:
            newest = box.pull(t)
            if code == rule.OK:
                if box.alive is False:
                    held = LOST
                elif (verdict := box.trouble(t)) is not None:
                    held = CODE[verdict]
                elif newest is not None and box.from_before_loss(newest):
                    held = rule.STALE
                else:
                    held = rule.OK
                age = t - newest.state.t if newest is not None else 0.0
                code = rule.trouble(age, newest is None, link.stale_after, held)
                leader = None if code in (rule.OK, rule.WAITING) else box.leader
            if newest is not None:
                s = newest.state
                views.append(rule.view(Pose(s.x, s.y, s.theta), s.v, s.omega, t - s.t,
                                       link.predict, self.d))
        return views, code, leader

    def tick(self, t: float, pose: Pose) -> Decision:
        """This tick's inputs from the follower's true ``pose`` and its leaders' data
        (:mod:`swarm.agent.rule`)."""
        lim = self.robot.limits or cfg.DEFAULT_LIMITS
        try:
            views, code, leader = self._views(t)
            v, w, cmd = rule.act(self.brain, pose, views, code == rule.OK, lambda: self.u,
                                 lim.brake_decel, lim.brake_alpha, self.dt)
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            return self._hold(self.fault(f"tick at t = {t:.3f} s: {type(exc).__name__}: {exc}"))
        self.u = (v, w)
        if cmd is None:
            return Decision(self.u, None, STATUSES[code], leader)
        return Decision(self.u, cmd, cmd.status)

    def _hold(self, decision: Decision) -> Decision:
        """Tell the estimator what was applied while the brain did not run."""
        estimator = getattr(self.brain, "estimator", None)
        if estimator is not None:
            try:
                estimator.applied(*decision.u)
            except Exception as exc:  # noqa: BLE001
                self.last_fault = f"estimator: {type(exc).__name__}: {exc}"[:200]
        return decision


def telemetry(
    formation: str, robot: str, seq: int, t: float, decision: Decision,
    inboxes: list[LeaderInbox], loop_hz: float, missed: int, faults: int = 0, late: int = 0,
) -> Telemetry:
    """The telemetry message of a robot's tick (robot process and simulator alike; a leader
    has no inboxes and no command)."""
    links = {box.leader: box.stats(t) for box in inboxes}
    cmd = decision.command
    loop = {"loop_hz": loop_hz, "missed": missed, "faults": faults, "late": late,
            "leader": decision.leader}
    if cmd is None:
        return Telemetry(formation, robot, seq, t, decision.status, None, None, decision.u,
                         decision.u, False, links, **loop)
    finite = math.isfinite(cmd.v_cmd) and math.isfinite(cmd.w_cmd)
    innovation, nis = cmd.innovation if cmd.innovation is not None else (None, None)
    return Telemetry(
        formation, robot, seq, t, decision.status, tuple(cmd.errors),
        None if cmd.estimate is None else tuple(cmd.estimate),
        (cmd.v_cmd, cmd.w_cmd) if finite else (0.0, 0.0), decision.u, cmd.saturated, links,
        innovation=innovation, nis=nis, **loop,
    )
