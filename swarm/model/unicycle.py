"""Kinematics of a differential-drive robot seen at an offset point (paper Eq. 1).

The controlled point sits a distance ``d`` (m) ahead of the wheel axle. With pose
``(x, y, theta)`` of that point in the world frame and inputs ``(v, omega)`` (m/s, rad/s):

    x'     = v cos(theta) - d omega sin(theta)
    y'     = v sin(theta) + d omega cos(theta)
    theta' = omega

Over a step of length ``dt`` with constant inputs (zero-order hold) the axle centre moves on
a circular arc, so the step has a closed form; :func:`step` uses it instead of Euler.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from swarm.model.angles import wrap


class Pose(NamedTuple):
    """Pose of a robot's offset point in the world frame: ``x``, ``y`` in m, ``theta`` in rad."""

    x: float
    y: float
    theta: float


def velocity(pose: Pose, v: float, omega: float, d: float) -> tuple[float, float, float]:
    """Time derivative ``(x', y', theta')`` of the offset point (Eq. 1), in m/s and rad/s."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (v * c - d * omega * s, v * s + d * omega * c, omega)


def _sinc(x: float) -> float:
    """sin(x)/x with its limit 1 at 0."""
    if abs(x) < 1e-6:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


def step(pose: Pose, v: float, omega: float, dt: float, d: float) -> Pose:
    """Exact zero-order-hold step of Eq. 1.

    The axle centre ``a = p - d (cos theta, sin theta)`` advances along the chord of its arc,

        a(t + dt) = a + v dt sinc(omega dt / 2) (cos(theta + omega dt / 2), sin(...)),

    and the offset point follows the new heading. The form has no branch at ``omega = 0``.

    Parameters
    ----------
    pose : Pose
        Current pose (m, m, rad).
    v, omega : float
        Linear (m/s) and angular (rad/s) velocity held over the step.
    dt : float
        Step length, s.
    d : float
        Offset of the controlled point ahead of the axle, m.

    Returns
    -------
    Pose
        Pose after ``dt``, heading wrapped to (-pi, pi].
    """
    x, y, th = pose
    half = 0.5 * omega * dt
    chord = v * dt * _sinc(half)
    mid = th + half
    th1 = th + omega * dt
    x1 = x + chord * math.cos(mid) + d * (math.cos(th1) - math.cos(th))
    y1 = y + chord * math.sin(mid) + d * (math.sin(th1) - math.sin(th))
    return Pose(x1, y1, wrap(th1))
