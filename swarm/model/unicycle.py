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
from swarm.model.xp import SCALAR, Namespace

__all__ = ["Pose", "velocity", "advance", "step"]


class Pose(NamedTuple):
    """Pose of a robot's offset point in the world frame: ``x``, ``y`` in m, ``theta`` in rad."""

    x: float
    y: float
    theta: float


def velocity(pose: Pose, v: float, omega: float, d: float) -> tuple[float, float, float]:
    """Time derivative ``(x', y', theta')`` of the offset point (Eq. 1), in m/s and rad/s."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (v * c - d * omega * s, v * s + d * omega * c, omega)


def _sinc(x, sin_x, xp: Namespace = SCALAR):
    """sin(x)/x from ``sin_x = sin(x)``, with its limit 1 at 0 (the series below 1e-6, where it
    is exact to rounding)."""
    small = xp.abs(x) < 1e-6
    if not xp.any(small):
        return sin_x / x
    return xp.where(small, 1.0 - x * x / 6.0, sin_x / xp.where(small, 1.0, x))


def advance(x, y, th, v, omega, dt, d: float, xp: Namespace = SCALAR, wrapped: bool = True):
    """Exact zero-order-hold step of Eq. 1 on coordinates: ``(x, y, theta)`` after ``dt``.

    The axle centre ``a = p - d (cos theta, sin theta)`` advances along the chord of its arc,

        a(t + dt) = a + v dt sinc(omega dt / 2) (cos(theta + omega dt / 2), sin(...)),

    and the offset point follows the new heading. With ``h = omega dt / 2`` and
    ``m = theta + h`` the two together are

        p(t + dt) = p + v dt sinc(h) (cos m, sin m) + 2 d sin(h) (-sin m, cos m),

    three sines and cosines where the textbook form takes seven, and no difference of two
    nearly equal cosines at small turns. The form has no branch at ``omega = 0``.

    Parameters
    ----------
    x, y, th : float or numpy.ndarray
        Current pose (m, m, rad).
    v, omega : float or numpy.ndarray
        Linear (m/s) and angular (rad/s) velocity held over the step.
    dt : float or numpy.ndarray
        Step length, s.
    d : float
        Offset of the controlled point ahead of the axle, m.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.
    wrapped : bool
        Wrap the heading to (-pi, pi]; ``False`` leaves ``theta + omega dt`` as it is, for a
        pose whose every use wraps its own angles (a predicted leader pose).

    Returns
    -------
    tuple
        ``(x, y, theta)`` after ``dt``.
    """
    turned = omega * dt
    half = 0.5 * turned
    sin_half = xp.sin(half)
    chord = v * dt * _sinc(half, sin_half, xp)
    mid = th + half
    cos_mid, sin_mid = xp.cos(mid), xp.sin(mid)
    # d (cos th1 - cos th, sin th1 - sin th) by the sum-to-product identities
    turn = 2.0 * d * sin_half
    x1 = x + chord * cos_mid - turn * sin_mid
    y1 = y + chord * sin_mid + turn * cos_mid
    return x1, y1, wrap(th + turned, xp) if wrapped else th + turned


def step(pose: Pose, v: float, omega: float, dt: float, d: float) -> Pose:
    """Exact zero-order-hold step of Eq. 1 (:func:`advance`) of one pose of floats.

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
    return Pose(*advance(pose[0], pose[1], pose[2], v, omega, dt, d))
