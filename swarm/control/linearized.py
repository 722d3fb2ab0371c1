"""The paper's linearization-based ``l-phi`` law (Sec. 3.2, with the errata of DESIGN.md).

Feed-forward ``u_ss`` holds the pair at the desired formation ``(l_d, phi_d)``:

    v_ss = v1 cos(theta12) - d w1 sin(theta12) - l_d w1 sin(theta12 + phi_d)
    w_ss = (v1 sin(theta12) + d w1 cos(theta12) + l_d w1 cos(theta12 + phi_d)) / d

The error ``e = [l - l_d, wrap(phi - phi_d)]`` obeys, linearized about ``e = 0``,
``e' = A e + B u0`` with ``u0 = u - u_ss`` and

    A = [[0, l_d w1], [-w1 / l_d, 0]]
    B = [[cos g0, d sin g0], [-sin g0 / l_d, d cos g0 / l_d]],   g0 = theta12 + phi_d.

The feedback is ``u = u_ss - diag(k1, k4) e`` with the schedule ``k1 = a cos(g0)`` and
``k4 = k1 l_d / d``, re-evaluated every step; then ``A - B K`` has trace ``-2 a cos^2(g0)`` and
determinant ``k1^2 cos^2(g0) + (w1 - k1 sin(g0))^2 > 0``: Hurwitz whenever ``cos(g0) != 0``.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.control.relative import Relative, Target
from swarm.model.angles import wrap


def feedforward(rel: Relative, target: Target, d: float) -> tuple[float, float]:
    """Steady-state inputs ``u_ss = (v_ss, w_ss)`` (m/s, rad/s) that hold ``(l_d, phi_d)``."""
    th12, v1, w1 = rel.theta12, rel.v1, rel.w1
    c12, s12 = math.cos(th12), math.sin(th12)
    g0 = th12 + target.phi
    v_ss = v1 * c12 - d * w1 * s12 - target.l * w1 * math.sin(g0)
    w_ss = (v1 * s12 + d * w1 * c12 + target.l * w1 * math.cos(g0)) / d
    return v_ss, w_ss


def linearization(rel: Relative, target: Target, d: float) -> tuple[np.ndarray, np.ndarray]:
    """The matrices ``(A, B)`` of the error dynamics linearized at ``e = 0, u0 = 0``."""
    w1, ld = rel.w1, target.l
    g0 = rel.theta12 + target.phi
    c, s = math.cos(g0), math.sin(g0)
    a = np.array([[0.0, ld * w1], [-w1 / ld, 0.0]])
    b = np.array([[c, d * s], [-s / ld, d * c / ld]])
    return a, b


def errors(rel: Relative, target: Target) -> tuple[float, float]:
    """Formation errors ``(l - l_d, wrap(phi - phi_d))`` in m and rad."""
    return rel.l - target.l, wrap(rel.phi - target.phi)


class Linearized:
    """The paper's gain-scheduled linearization-based controller.

    Parameters
    ----------
    a : float
        Design gain, 1/s: the closed loop's poles have real parts summing to ``-2 a cos^2(g0)``.
    d : float
        Offset of the controlled point, m.
    """

    def __init__(self, a: float, d: float) -> None:
        self.a, self.d = a, d

    def gains(self, rel: Relative, target: Target) -> tuple[float, float]:
        """The scheduled gains ``(k1, k4)``: ``k1 = a cos(g0)`` (1/s), ``k4 = k1 l_d / d`` (1/s)."""
        k1 = self.a * math.cos(rel.theta12 + target.phi)
        return k1, k1 * target.l / self.d

    def __call__(self, rel: Relative, target: Target) -> tuple[float, float]:
        v_ss, w_ss = feedforward(rel, target, self.d)
        e1, e2 = errors(rel, target)
        k1, k4 = self.gains(rel, target)
        return v_ss - k1 * e1, w_ss - k4 * e2
