"""An ``l-phi`` leader-follower pair: its state, its target, and its error dynamics.

The quantities every ``l-phi`` law and observer share (paper Sec. 3, with the errata of
docs/design.md). Feed-forward ``u_ss`` holds the pair at the desired formation ``(l_d, phi_d)``:

    v_ss = v1 cos(theta12) - d w1 sin(theta12) - l_d w1 sin(theta12 + phi_d)
    w_ss = (v1 sin(theta12) + d w1 cos(theta12) + l_d w1 cos(theta12 + phi_d)) / d

The error ``e = [l - l_d, wrap(phi - phi_d)]`` obeys, linearized about ``e = 0``,
``e' = A e + B u0`` with ``u0 = u - u_ss`` and

    A = [[0, l_d w1], [-w1 / l_d, 0]]
    B = [[cos g0, d sin g0], [-sin g0 / l_d, d cos g0 / l_d]],   g0 = theta12 + phi_d.

Every field may be a float or an array over runs (with ``xp = numpy``; see
:mod:`swarm.model.xp`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm.model.angles import wrap
from swarm.model.xp import SCALAR, Namespace

__all__ = ["Relative", "Target", "feedforward", "linear_terms", "linearization", "errors"]


class Relative(NamedTuple):
    """The ``l-phi`` state of a leader-follower pair and the leader's inputs.

    Attributes
    ----------
    l : float
        Distance between the offset points, m (measured or estimated).
    phi : float
        Bearing of the follower from the leader's heading, rad (measured or estimated).
    theta12 : float
        ``wrap(theta1 - theta2)``, rad.
    v1, w1 : float
        Leader's linear (m/s) and angular (rad/s) velocity.
    """

    l: float
    phi: float
    theta12: float
    v1: float
    w1: float


class Target(NamedTuple):
    """Desired ``l-phi`` formation: distance ``l`` (m) and bearing ``phi`` (rad)."""

    l: float
    phi: float


def feedforward(rel: Relative, target: Target, d: float,
                xp: Namespace = SCALAR) -> tuple[float, float]:
    """Steady-state inputs ``u_ss = (v_ss, w_ss)`` (m/s, rad/s) that hold ``(l_d, phi_d)``."""
    th12, v1, w1 = rel.theta12, rel.v1, rel.w1
    c12, s12 = xp.cos(th12), xp.sin(th12)
    g0 = th12 + target.phi
    v_ss = v1 * c12 - d * w1 * s12 - target.l * w1 * xp.sin(g0)
    w_ss = (v1 * s12 + d * w1 * c12 + target.l * w1 * xp.cos(g0)) / d
    return v_ss, w_ss


def linear_terms(rel: Relative, target: Target, d: float, xp: Namespace = SCALAR) -> tuple:
    """The entries ``(a12, a21, b11, b12, b21, b22)`` of ``(A, B)`` (``a11 = a22 = 0``)."""
    w1, ld = rel.w1, target.l
    g0 = rel.theta12 + target.phi
    c, s = xp.cos(g0), xp.sin(g0)
    return ld * w1, -w1 / ld, c, d * s, -s / ld, d * c / ld


def linearization(rel: Relative, target: Target, d: float) -> tuple[np.ndarray, np.ndarray]:
    """The matrices ``(A, B)`` of the error dynamics linearized at ``e = 0, u0 = 0``."""
    a12, a21, b11, b12, b21, b22 = linear_terms(rel, target, d)
    return np.array([[0.0, a12], [a21, 0.0]]), np.array([[b11, b12], [b21, b22]])


def errors(rel: Relative, target: Target, xp: Namespace = SCALAR) -> tuple[float, float]:
    """Formation errors ``(l - l_d, wrap(phi - phi_d))`` in m and rad."""
    return rel.l - target.l, wrap(rel.phi - target.phi, xp)
