"""What a robot does at one tick, given its role: the same code in the robot process and in
the simulator.

A :class:`LeaderRole` evaluates its profile. A :class:`FollowerRole` pulls the newest
delivered sample of each leader from its inboxes (:class:`swarm.net.inbox.LeaderInbox`, which
apply the link's latency, jitter and loss), decides whether the data is usable, predicts each
leader forward to now (unless the link says ``predict = false``) and calls its brain
(:mod:`swarm.control.follower`); with no usable data it brakes to a stop within its limits.
Nothing here touches the network or a clock: callers pass the run time ``t``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm import config as cfg
from swarm.control.factory import build_follower
from swarm.control.follower import Command, LeaderView, LLFollower
from swarm.estimation.prediction import predict_pose
from swarm.model.unicycle import Pose
from swarm.net.impairment import Impairment, link_rng
from swarm.net.inbox import LeaderInbox
from swarm.net.messages import Telemetry

WAITING = "waiting"


class Decision(NamedTuple):
    """A role's output at one tick: inputs (m/s, rad/s), the brain's command if it ran, status."""

    u: tuple[float, float]
    command: Command | None
    status: str


class LeaderRole:
    """A leader: inputs from its profile of ``t``."""

    def __init__(self, robot: cfg.Robot) -> None:
        self.profile = robot.profile()

    def tick(self, t: float, pose: Pose) -> Decision:
        return Decision(self.profile(t), None, "ok")


def brake(u: tuple[float, float], limits: cfg.Limits, dt: float) -> tuple[float, float]:
    """Inputs one period ``dt`` (s) closer to standstill at the braking decelerations."""
    v, w = u
    v = math.copysign(max(0.0, abs(v) - limits.brake_decel * dt), v)
    w = math.copysign(max(0.0, abs(w) - limits.brake_alpha * dt), w)
    return v, w


class FollowerRole:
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
        self.brain = build_follower(robot, config.d, config.dt,
                                    np.random.default_rng([config.seed, index]))
        self.inboxes = [
            LeaderInbox(config.name, lid, Impairment.from_link(robot.link,
                                                               link_rng(config.seed, index, j)),
                        clock)
            for j, lid in enumerate(config.leaders_of(robot))
        ]
        self.u = (0.0, 0.0)

    def _views(self, t: float) -> tuple[list[LeaderView], str | None]:
        views, trouble = [], None
        link = self.robot.link
        for box in self.inboxes:
            newest = box.pull(t)
            if box.alive is False:
                trouble = trouble or f"lost:{box.leader}"
            elif newest is None:
                trouble = trouble or WAITING
            elif t - newest.state.t > link.stale_after:
                trouble = trouble or f"stale:{box.leader}"
            if newest is not None:
                s = newest.state
                pose = Pose(s.x, s.y, s.theta)
                if link.predict:
                    pose = predict_pose(pose, s.v, s.omega, t - s.t, self.d)
                views.append(LeaderView(pose, s.v, s.omega))
        return views, trouble

    def tick(self, t: float, pose: Pose) -> Decision:
        """This tick's inputs from the follower's true ``pose`` and its leaders' data."""
        views, trouble = self._views(t)
        if trouble is not None:
            self.u = brake(self.u, self.robot.limits, self.dt)
            estimator = getattr(self.brain, "estimator", None)
            if estimator is not None:
                estimator.applied(*self.u)
            return Decision(self.u, None, trouble)
        brain = self.brain
        cmd = brain.tick(pose, (views[0], views[1]) if isinstance(brain, LLFollower)
                         else views[0])
        self.u = (cmd.v, cmd.w)
        return Decision(self.u, cmd, cmd.status)


def telemetry(
    formation: str, robot: str, seq: int, t: float, decision: Decision,
    inboxes: list[LeaderInbox], loop_hz: float, missed: int,
) -> Telemetry:
    """The telemetry message of a follower's tick (robot process and simulator alike)."""
    links = {box.leader: box.stats(t) for box in inboxes}
    cmd = decision.command
    if cmd is None:
        return Telemetry(formation, robot, seq, t, decision.status, None, None, decision.u,
                         decision.u, False, links, loop_hz, missed)
    finite = math.isfinite(cmd.v_cmd) and math.isfinite(cmd.w_cmd)
    return Telemetry(
        formation, robot, seq, t, decision.status, tuple(cmd.errors),
        None if cmd.estimate is None else tuple(cmd.estimate),
        (cmd.v_cmd, cmd.w_cmd) if finite else (0.0, 0.0), decision.u, cmd.saturated, links,
        loop_hz, missed,
    )
