"""Relative geometry of leader-follower pairs (paper Eqs. 2-3, docs/design.md section 2).

``l-phi``: leader 1, follower 2. ``l`` is the distance between their offset points (m) and
``phi`` the bearing of the follower seen from the leader, measured from the leader's heading
(rad; a follower straight behind has ``phi = pi``):

    l = |p1 - p2|,  eps12 = atan2(y1 - y2, x1 - x2),  phi = wrap(pi - theta1 + eps12)
    theta12 = wrap(theta1 - theta2),  gamma = theta12 + phi

``l-l``: follower 3 keeps the distances to leaders 1 and 2; each obeys the ``l'`` equation of
its own ``l-phi`` pair.
"""

from __future__ import annotations

import math

from swarm.model.angles import wrap
from swarm.model.unicycle import Pose
from swarm.model.xp import SCALAR, Namespace

__all__ = [
    "l_phi",
    "range_and_direction",
    "theta12",
    "l_phi_rates",
    "place_follower",
    "relative_step_inputs",
]


def l_phi(leader: Pose, follower: Pose, xp: Namespace = SCALAR) -> tuple[float, float]:
    """Distance ``l`` (m) and bearing ``phi`` (rad, in (-pi, pi]) of ``follower`` from ``leader``.

    Both poses in the same world frame; the result does not depend on that frame. The poses'
    coordinates are floats, or arrays over runs with ``xp = numpy``.
    """
    l, eps = range_and_direction(leader, follower, xp)
    return l, wrap(math.pi - leader[2] + eps, xp)


def range_and_direction(leader: Pose, follower: Pose,
                        xp: Namespace = SCALAR) -> tuple[float, float]:
    """``l = |p1 - p2|`` (m) and ``eps12 = atan2(y1 - y2, x1 - x2)`` (rad), the direction from
    the follower to the leader in the world frame (rad, in (-pi, pi])."""
    dx = leader[0] - follower[0]
    dy = leader[1] - follower[1]
    return xp.hypot(dx, dy), xp.arctan2(dy, dx)


def theta12(leader: Pose, follower: Pose, xp: Namespace = SCALAR) -> float:
    """Heading of the leader relative to the follower, ``wrap(theta1 - theta2)``, rad."""
    return wrap(leader[2] - follower[2], xp)


def l_phi_rates(
    l: float, phi: float, th12: float, v1: float, w1: float, v2: float, w2: float, d: float,
    xp: Namespace = SCALAR,
) -> tuple[float, float]:
    """Time derivatives ``(l', phi')`` of Eq. 3, in m/s and rad/s.

        l'   = -v1 cos(phi) - w1 d sin(phi) + v2 cos(gamma) + w2 d sin(gamma)
        phi' = (v1 sin(phi) - w1 d cos(phi) - v2 sin(gamma) + w2 d cos(gamma) - l w1) / l

    with ``gamma = theta12 + phi``.
    """
    g = th12 + phi
    cp, sp, cg, sg = xp.cos(phi), xp.sin(phi), xp.cos(g), xp.sin(g)
    ldot = -v1 * cp - w1 * d * sp + v2 * cg + w2 * d * sg
    phidot = (v1 * sp - w1 * d * cp - v2 * sg + w2 * d * cg - l * w1) / l
    return ldot, phidot


def place_follower(leader: Pose, l: float, phi: float, theta: float,
                   xp: Namespace = SCALAR) -> Pose:
    """Pose at distance ``l`` (m) and bearing ``phi`` (rad) from ``leader``, heading ``theta``.

    Inverse of :func:`l_phi`.
    """
    a = leader[2] + phi
    return Pose(leader[0] + l * xp.cos(a), leader[1] + l * xp.sin(a), wrap(theta, xp))


def relative_step_inputs(l: float, phi: float, th12: float,
                         xp: Namespace = SCALAR) -> tuple[Pose, Pose]:
    """A leader and follower pose pair in the leader's frame realising ``(l, phi, theta12)``.

    The leader sits at the origin heading along +x, so the pair's relative geometry is the given
    one; useful for propagating ``(l, phi)`` through the exact kinematics.
    """
    leader = Pose(0.0, 0.0, 0.0)
    return leader, place_follower(leader, l, phi, -th12, xp)
