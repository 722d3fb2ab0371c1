"""Build a follower's brain from its config: the one place config meets the laws.

One factory for one robot and for a batch of runs alike. A brain is built over *columns*:
``(run's config, robot id)`` pairs. With ``xp = SCALAR`` there is one column and every number
is a float (the robot process and the reference simulator); with ``xp = numpy`` every number
is an array over the columns (the batch simulator stacks the followers of one
:func:`brain_kind`, each of its runs a column). A new controller or observer kind is added
here, in :func:`law` or :func:`estimator`, and nowhere else.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from swarm import config as cfg
from swarm.agent.follower import Limits, LLFollower, LPhiFollower, Noise
from swarm.control.iol import IOL
from swarm.control.linearized import Linearized
from swarm.control.ll import LL
from swarm.control.lqr import LQR
from swarm.estimation.luenberger import Luenberger
from swarm.model.pair import Target
from swarm.model.xp import SCALAR, Namespace

__all__ = ["Columns", "brain", "brain_kind", "build_follower", "column", "controller", "estimator",
           "law", "limits", "link", "ll_law", "noise_var", "targets"]

Columns = Sequence[tuple[cfg.Config, str]]
"""What a brain is over: ``(run's config, robot id)`` per column (one, for a robot alone)."""


def controller(robot: cfg.Robot) -> cfg.Controller:
    """The robot's controller (the default where a Robot built in code has none)."""
    return robot.controller or cfg.DEFAULT_CONTROLLER


def limits(robot: cfg.Robot) -> cfg.Limits:
    return robot.limits or cfg.DEFAULT_LIMITS


def link(robot: cfg.Robot) -> cfg.Link:
    return robot.link or cfg.DEFAULT_LINK


def noise_var(robot: cfg.Robot) -> float:
    """Variance of the robot's range measurement, m^2."""
    return (robot.sensor or cfg.DEFAULT_SENSOR).range_noise_var


def column(cols: Columns, get: Callable[[cfg.Robot], float], xp: Namespace = np):
    """``get(robot)`` of each column's robot: a float array over the columns, or with
    ``xp = SCALAR`` the one column's float."""
    if xp is SCALAR:
        c, rid = cols[0]
        return float(get(c.robot(rid)))
    return np.array([float(get(c.robot(rid))) for c, rid in cols])


def _first(cols: Columns) -> tuple[cfg.Config, cfg.Robot]:
    c, rid = cols[0]
    return c, c.robot(rid)


def law(cols: Columns, xp: Namespace = SCALAR):
    """The l-phi law of the columns (:mod:`swarm.control`)."""
    c, r0 = _first(cols)
    c0, d, dt = controller(r0), c.d, c.dt

    def col(get):
        return column(cols, lambda r: get(controller(r)), xp)

    if isinstance(c0, cfg.IOL):
        return IOL(col(lambda c: c.k[0]), col(lambda c: c.k[1]), d, xp)
    if isinstance(c0, cfg.Linearized):
        return Linearized(col(lambda c: c.a), d, xp)
    if isinstance(c0, cfg.LQR):
        return LQR((col(lambda c: c.q[0]), col(lambda c: c.q[1])),
                   (col(lambda c: c.r[0]), col(lambda c: c.r[1])), d,
                   dt if c0.discrete else None, xp)
    raise TypeError(f"unknown controller {c0!r}")


def ll_law(cols: Columns, xp: Namespace = SCALAR) -> LL:
    """The l-l law of the columns (config validation admits only ``iol`` gains for l-l)."""
    def col(i):
        return column(cols, lambda r: controller(r).k[i], xp)

    return LL(col(0), col(1), cols[0][0].d, xp=xp)


def estimator(cols: Columns, target: Target, xp: Namespace = SCALAR):
    """The bearing estimator of the columns, or ``None`` when the bearing is measured."""
    c, r0 = _first(cols)
    o0, d, dt = r0.observer, c.d, c.dt
    if o0 is None or isinstance(o0, cfg.NoObserver):
        return None

    def col(get):
        return column(cols, lambda r: get(r.observer), xp)

    if isinstance(o0, cfg.Luenberger):
        return Luenberger(col(lambda o: o.h1), target, d, dt, xp)
    if isinstance(o0, cfg.EKF):
        q = (col(lambda o: o.q[0]), col(lambda o: o.q[1]))
        p0 = (col(lambda o: o.p0[0]), col(lambda o: o.p0[1]))
        var = column(cols, noise_var, xp)
        if xp is SCALAR:
            from swarm.estimation.ekf import EKF  # deferred: filterpy is slow to import

            return EKF(q, p0, var, target.phi, d, dt)
        from swarm.estimation.ekf_batch import BatchEKF

        return BatchEKF(q, p0, var, target.phi, d, dt, xp)
    raise TypeError(f"unknown observer {o0!r}")


def targets(cols: Columns, xp: Namespace = SCALAR) -> tuple:
    """The followers' targets: ``(l_d, phi_d)`` for l-phi, ``(l13_d, l23_d)`` for l-l."""
    _, r0 = _first(cols)
    if isinstance(r0.follow, cfg.LPhi):
        return (column(cols, lambda r: r.follow.l, xp), column(cols, lambda r: r.follow.phi, xp))
    return (column(cols, lambda r: r.follow.l[0], xp), column(cols, lambda r: r.follow.l[1], xp))


def brain(cols: Columns, xp: Namespace = SCALAR, noise=None) -> LPhiFollower | LLFollower:
    """The followers' brain over the columns.

    ``noise`` draws the range noise (anything with ``draw(take)``); by default, for one
    robot, a generator seeded ``[seed, robot index]``: the stream the same robot draws from
    in a batch (:class:`swarm.sim.streams.NormalStreams`).
    """
    c0, robot = _first(cols)
    if robot.follow is None:
        raise ValueError(f"robot {robot.id!r} is a leader")
    if noise is None:
        index = [r.id for r in c0.robots].index(robot.id)
        noise = Noise(np.random.default_rng([c0.seed, index]))
    std = column(cols, lambda r: math.sqrt(noise_var(r)), xp)
    lim = Limits(column(cols, lambda r: limits(r).v_max, xp),
                 column(cols, lambda r: limits(r).omega_max, xp), limits(robot).saturation)
    goal = targets(cols, xp)
    if isinstance(robot.follow, cfg.LPhi):
        target = Target(*goal)
        return LPhiFollower(law(cols, xp), target, estimator(cols, target, xp), std, lim,
                            xp=xp, noise=noise)
    return LLFollower(ll_law(cols, xp), goal, std, lim, xp=xp, noise=noise)


def build_follower(config: cfg.Config, robot: cfg.Robot) -> LPhiFollower | LLFollower:
    """The brain of one follower ``robot`` of ``config``, on floats."""
    return brain([(config, robot.id)])


def brain_kind(robot: cfg.Robot) -> tuple:
    """What followers must share to run as one stacked brain: scheme, law, observer kind and
    saturation mode (their numbers may differ)."""
    c, o = controller(robot), robot.observer
    return (robot.relation.scheme, type(c).__name__, getattr(c, "discrete", None),
            type(o).__name__, limits(robot).saturation)
