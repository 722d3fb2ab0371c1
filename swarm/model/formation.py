"""A follower's relation to its leaders: its scheme, its target, its true errors, its slot.

The one definition of each formation quantity, used by the simulator, the analysis of
recordings and the live view alike (docs/design.md sections 2 and 5). Poses are ``(x, y, theta)``
of the robots' offset points in one world frame (m, m, rad).

``l-phi`` (follower of one leader): the measured pair is ``q = (l, phi)`` of
:func:`swarm.model.geometry.l_phi`, the target ``(l_d, phi_d)``, the errors
``e = (l - l_d, wrap(phi - phi_d))`` in m and rad. The slot is the point at distance ``l_d``
and bearing ``phi_d`` from the leader.

``l-l`` (follower of two leaders): ``q = (l13, l23)``, the distances to each leader, the
target ``(l13_d, l23_d)``, the errors ``e = (l13 - l13_d, l23 - l23_d)`` in m and m. The slot
is the intersection of the two distance circles on the follower's side.

A run *diverges* at the first tick where an error is not finite or a distance error exceeds
:data:`DIVERGENCE_FACTOR` times its target distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np

from swarm.model.angles import wrap
from swarm.model.geometry import l_phi, place_follower
from swarm.model.unicycle import Pose
from swarm.model.xp import SCALAR, Namespace

__all__ = [
    "DIVERGENCE_FACTOR",
    "Relation",
    "measure",
    "difference",
    "errors",
    "true_errors",
    "error_series",
    "slot",
    "divergence_bounds",
    "is_diverged",
]

Scheme = Literal["l-phi", "l-l"]
DIVERGENCE_FACTOR = 10.0


class Relation(NamedTuple):
    """What a follower keeps to its leaders.

    Attributes
    ----------
    scheme : {"l-phi", "l-l"}
        ``l-phi``: distance and bearing to one leader; ``l-l``: distances to two leaders.
    leaders : tuple of str
        The leader ids: one for ``l-phi``, two for ``l-l``.
    target : tuple of float
        ``(l_d, phi_d)`` in m and rad for ``l-phi``; ``(l13_d, l23_d)`` in m for ``l-l``.
    """

    scheme: Scheme
    leaders: tuple[str, ...]
    target: tuple[float, float]


def measure(rel: Relation, own: Pose, leaders: Sequence[Pose],
            xp: Namespace = SCALAR) -> tuple[float, float]:
    """The pair's true ``q``: ``(l, phi)`` (m, rad) for ``l-phi``, ``(l13, l23)`` (m) for ``l-l``.

    ``leaders`` are the leaders' poses in the order of ``rel.leaders``; coordinates are
    floats, or arrays over runs with ``xp = numpy``.
    """
    if rel.scheme == "l-phi":
        return l_phi(leaders[0], own, xp)
    # Distances only: the bearings l_phi would compute too are not needed (every tick, each
    # l-l follower).
    a, b = leaders
    return (xp.hypot(a[0] - own[0], a[1] - own[1]), xp.hypot(b[0] - own[0], b[1] - own[1]))


def difference(rel: Relation, a: Sequence[float], b: Sequence[float],
               xp: Namespace = SCALAR) -> tuple[float, float]:
    """``a - b`` of two pair quantities (see :func:`measure`), the bearing wrapped for ``l-phi``.

    The formation errors are ``difference(rel, q, rel.target)``; an estimate's error is
    ``difference(rel, estimate, q)``.
    """
    if rel.scheme == "l-phi":
        return a[0] - b[0], wrap(a[1] - b[1], xp)
    return a[0] - b[0], a[1] - b[1]


def errors(rel: Relation, q: Sequence[float], xp: Namespace = SCALAR) -> tuple[float, float]:
    """Formation errors of a measured ``q`` (see :func:`measure`) against ``rel.target``."""
    return difference(rel, q, rel.target, xp)


def true_errors(rel: Relation, own: Pose, leaders: Sequence[Pose]) -> tuple[float, float]:
    """Formation errors from true poses: :func:`errors` of :func:`measure`."""
    return errors(rel, measure(rel, own, leaders))


def error_series(rel: Relation, own: np.ndarray, leaders: Sequence[np.ndarray]) -> np.ndarray:
    """Errors ``(K, 2)`` from pose series ``(K, 3)``; NaN rows where any pose is NaN."""
    out = np.full((len(own), 2), np.nan)
    for i in range(len(own)):
        poses = [own[i], *(p[i] for p in leaders)]
        if any(math.isnan(p[0]) for p in poses):
            continue
        out[i] = true_errors(rel, Pose(*own[i]), [Pose(*p[i]) for p in leaders])
    return out


def slot(
    rel: Relation, own: Pose | None, leaders: Sequence[Pose]
) -> tuple[float, float] | None:
    """Where the follower should be (m, world frame) given its leaders' poses.

    ``None`` for an ``l-l`` follower whose leaders are too far apart, too close, or on one
    point for the two circles to meet. ``own``, the follower's pose, decides which of the two
    ``l-l`` intersections (the one nearer the follower); ``l-phi`` does not need it.
    """
    if rel.scheme == "l-phi":
        p = place_follower(leaders[0], rel.target[0], rel.target[1], 0.0)
        return p[0], p[1]
    a, b = leaders
    ra, rb = rel.target
    dx, dy = b[0] - a[0], b[1] - a[1]
    dist = math.hypot(dx, dy)
    if dist == 0 or dist > ra + rb or dist < abs(ra - rb):
        return None
    along = (ra * ra - rb * rb + dist * dist) / (2 * dist)
    h = math.sqrt(max(ra * ra - along * along, 0.0))
    mx, my = a[0] + along * dx / dist, a[1] + along * dy / dist
    c1 = (mx - h * dy / dist, my + h * dx / dist)
    c2 = (mx + h * dy / dist, my - h * dx / dist)
    d1 = math.hypot(c1[0] - own[0], c1[1] - own[1])
    d2 = math.hypot(c2[0] - own[0], c2[1] - own[1])
    return c1 if d1 <= d2 else c2


def divergence_bounds(rel: Relation) -> tuple[float, float]:
    """Largest error magnitudes before a run counts as diverged: distances only.

    ``l-phi``: ``(10 l_d, inf)`` (a bearing error is bounded by pi anyway); ``l-l``:
    ``(10 l13_d, 10 l23_d)``.
    """
    first = DIVERGENCE_FACTOR * rel.target[0]
    second = DIVERGENCE_FACTOR * rel.target[1] if rel.scheme == "l-l" else math.inf
    return first, second


def is_diverged(rel: Relation, errors: np.ndarray | Sequence[float]) -> bool:
    """Whether errors ``(2,)`` or ``(K, 2)`` hold a non-finite value or exceed the bounds.

    One tick's errors are checked in plain Python (the simulator asks every tick, where
    numpy's call overhead would dominate), a series with numpy; the rule is the same.
    """
    bounds = divergence_bounds(rel)
    if isinstance(errors, np.ndarray) and errors.ndim == 2:
        return not (np.isfinite(errors).all() and (np.abs(errors) <= bounds).all())
    return not all(math.isfinite(x) and abs(x) <= b for x, b in zip(errors, bounds, strict=True))
