"""The follower's decision rule: from its view of its leaders to what it does this tick.

Written once, over the array namespace the laws use (:mod:`swarm.model.xp`): the robot's
:class:`swarm.agent.role.FollowerRole` calls it on floats, the batch simulator's
:class:`swarm.sim.squad.Squad` on arrays over runs. For each leader, in the order the config
names them:

1. **Trouble** (:func:`trouble`): the link's own verdict first (the inbox's ``lost``,
   ``contested``, ``probation``, or ``stale`` for data from before the leader's token last
   went away; none in the simulator), then ``waiting`` (no sample yet), then ``stale`` (the
   newest sample is older than ``stale_after``, s). The first leader in trouble decides the
   follower's status (:func:`first`).
2. **View** (:func:`view`): the sample's pose predicted forward over its age with the inputs
   it claims (unless the link says ``predict = false``).
3. **Act** (:func:`act`): with no trouble the brain runs (sense, estimate, law, saturation:
   :mod:`swarm.agent.follower`); otherwise the follower brakes from its last inputs at its
   braking decelerations, and its estimator is told what was applied either way.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from swarm.agent.follower import Command, LeaderView
from swarm.control.saturation import brake
from swarm.estimation.prediction import predict_pose
from swarm.model.unicycle import Pose
from swarm.model.xp import SCALAR, Namespace
from swarm.wire.status import CODE, Status

OK, WAITING, STALE = CODE[Status.OK], CODE[Status.WAITING], CODE[Status.STALE]

__all__ = ["OK", "STALE", "WAITING", "act", "first", "leaders", "trouble", "view"]


def trouble(age, waiting, stale_after, held=OK, xp: Namespace = SCALAR):
    """The status code (:data:`swarm.wire.status.CODE`) a follower brakes with because of
    one leader, or :data:`OK`.

    Parameters
    ----------
    age : float or ndarray
        Age of the leader's newest sample at this tick (s); ignored where ``waiting``.
    waiting : bool or ndarray
        No sample has been delivered yet.
    stale_after : float or ndarray
        The link's staleness bound (s).
    held : int or ndarray
        The link's own verdict (a status code, :data:`OK` if none).
    """
    if xp is SCALAR:
        if held != OK:
            return held
        if waiting:
            return WAITING
        return STALE if age > stale_after else OK
    code = xp.where(waiting, WAITING, xp.where(age > stale_after, STALE, OK))
    return code if held is OK else xp.where(held != OK, held, code)


def first(so_far, this, xp: Namespace = SCALAR):
    """The follower's trouble after one more leader: the earlier leader's, if it had one."""
    if xp is SCALAR:
        return this if so_far == OK else so_far
    return xp.where(so_far == OK, this, so_far)


def view(pose: Pose, v, w, age, predict, d: float, xp: Namespace = SCALAR) -> LeaderView:
    """A leader as the follower acts on it: its sample's pose moved on over ``age`` (s) with
    the sample's inputs ``v, w`` (reference point at offset ``d``, m), where ``predict``."""
    if predict is False:
        return LeaderView(pose, v, w)
    ahead = predict_pose(pose, v, w, age, d, xp)
    if predict is True:
        return LeaderView(ahead, v, w)
    return LeaderView(Pose(*(xp.where(predict, a, b) for a, b in zip(ahead, pose, strict=True))),
                      v, w)


def leaders(views: Sequence[LeaderView]):
    """The brain's leader argument: the one view of an l-phi follower, or the two of l-l."""
    return views[0] if len(views) == 1 else (views[0], views[1])


def act(brain, own: Pose, views: Sequence[LeaderView], ran, last: Callable[[], tuple],
        decel, alpha, dt: float, xp: Namespace = SCALAR,
        live=True) -> tuple[object, object, Command | None]:
    """This tick's inputs ``(v, w, command)``: the brain's where ``ran``, else the last inputs
    (``last()``, asked only if some column brakes) one period ``dt`` (s) closer to standstill
    at ``decel`` (m/s^2) and ``alpha`` (rad/s^2); ``command`` is ``None`` when the brain did
    not run at all. The estimator, if any, is told what was applied to the ``live`` columns
    (it ran, or it braked; ``live`` may be a callable, asked only then)."""
    if ran is False:
        v, w = brake(*last(), decel, alpha, dt, xp)
        cmd = None
    else:
        cmd = brain.tick(own, leaders(views), ran)
        v, w = cmd.v, cmd.w
        if ran is True:
            return v, w, cmd
        bv, bw = brake(*last(), decel, alpha, dt, xp)
        v, w = xp.where(ran, v, bv), xp.where(ran, w, bw)
    estimator = getattr(brain, "estimator", None)
    if estimator is not None:
        estimator.applied(v, w, live() if callable(live) else live)
    return v, w, cmd
