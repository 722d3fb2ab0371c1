"""Prediction of a leader's state reported with a delay.

A follower acting on a leader state that is ``tau`` s old carries a steady error of order
``tau`` times the leader's rate of change. Holding the leader's reported inputs ``(v, w)`` over
the age of the sample and stepping the exact kinematics brings it to "now".
"""

from __future__ import annotations

from swarm.model.unicycle import Pose, advance
from swarm.model.xp import SCALAR, Namespace

__all__ = ["predict_pose"]


def predict_pose(pose: Pose, v, w, age, d: float, xp: Namespace = SCALAR) -> Pose:
    """Leader pose ``age`` s after ``pose``, its inputs held (exact ZOH). ``age <= 0`` keeps it.

    The pose's coordinates and the other arguments may be arrays over runs (``xp = numpy``).
    The heading is not wrapped (it is within a turn of the sample's): the follower's bearing
    and relative heading, the only uses of it, wrap their own results.
    """
    ahead = age > 0.0
    if not xp.any(ahead):  # every sample is of this instant (or from the future: kept)
        return Pose(*pose)
    x, y, th = advance(pose[0], pose[1], pose[2], v, w, xp.where(ahead, age, 0.0), d, xp,
                       wrapped=False)
    if xp.all(ahead):
        return Pose(x, y, th)
    return Pose(xp.where(ahead, x, pose[0]), xp.where(ahead, y, pose[1]),
                xp.where(ahead, th, pose[2]))
