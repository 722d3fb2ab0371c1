"""Prediction of a leader's state reported with a delay.

A follower acting on a leader state that is ``tau`` s old carries a steady error of order
``tau`` times the leader's rate of change. Holding the leader's reported inputs ``(v, w)`` over
the age of the sample and stepping the exact kinematics brings it to "now".
"""

from __future__ import annotations

from swarm.model.unicycle import Pose, step


def predict_pose(pose: Pose, v: float, w: float, age: float, d: float) -> Pose:
    """Leader pose ``age`` s after ``pose``, its inputs held (exact ZOH). ``age <= 0`` keeps it."""
    if age <= 0.0:
        return Pose(*pose)
    return step(pose, v, w, age, d)
