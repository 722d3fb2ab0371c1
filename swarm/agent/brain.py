"""Build a follower's brain from its config table (the one place config meets the laws)."""

from __future__ import annotations

import math

import numpy as np

from swarm import config as cfg
from swarm.agent.follower import Limits, LLFollower, LPhiFollower
from swarm.control.iol import IOL
from swarm.control.linearized import Linearized
from swarm.control.ll import LL
from swarm.control.lqr import LQR
from swarm.estimation.luenberger import Luenberger
from swarm.model.pair import Target


def _law(c: cfg.Controller, d: float, dt: float):
    if isinstance(c, cfg.IOL):
        return IOL(c.k[0], c.k[1], d)
    if isinstance(c, cfg.Linearized):
        return Linearized(c.a, d)
    if isinstance(c, cfg.LQR):
        return LQR(c.q, c.r, d, dt if c.discrete else None)
    raise TypeError(f"unknown controller {c!r}")


def _estimator(o: cfg.Observer | None, target: Target, noise_var: float, d: float, dt: float):
    if o is None or isinstance(o, cfg.NoObserver):
        return None
    if isinstance(o, cfg.Luenberger):
        return Luenberger(o.h1, target, d, dt)
    if isinstance(o, cfg.EKF):
        from swarm.estimation.ekf import EKF  # deferred: filterpy is slow to import

        return EKF(o.q, o.p0, noise_var, target.phi, d, dt)
    raise TypeError(f"unknown observer {o!r}")


def build_follower(
    robot: cfg.Robot, d: float, dt: float, rng: np.random.Generator
) -> LPhiFollower | LLFollower:
    """The follower brain configured by ``robot`` (offset ``d`` m, control period ``dt`` s)."""
    follow = robot.follow
    if follow is None:
        raise ValueError(f"robot {robot.id!r} is a leader")
    # A loaded config has its defaults filled in; a Robot built in code may not.
    controller = robot.controller or cfg.DEFAULT_CONTROLLER
    noise_var = (robot.sensor or cfg.DEFAULT_SENSOR).range_noise_var
    lim = robot.limits or cfg.DEFAULT_LIMITS
    limits = Limits(lim.v_max, lim.omega_max, lim.saturation)
    if isinstance(follow, cfg.LPhi):
        target = Target(follow.l, follow.phi)
        return LPhiFollower(
            _law(controller, d, dt),
            target,
            _estimator(robot.observer, target, noise_var, d, dt),
            math.sqrt(noise_var),
            limits,
            rng,
        )
    assert isinstance(controller, cfg.IOL), "config validation admits only iol for l-l"
    return LLFollower(
        LL(controller.k[0], controller.k[1], d), follow.l, math.sqrt(noise_var), limits, rng
    )
