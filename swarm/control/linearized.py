"""The paper's linearization-based ``l-phi`` law (Sec. 3.2, with the errata of docs/design.md).

On the error dynamics of :mod:`swarm.model.pair` (feed-forward ``u_ss``, matrices ``A, B``
at ``g0 = theta12 + phi_d``), the feedback is ``u = u_ss - diag(k1, k4) e`` with the schedule
``k1 = a cos(g0)`` and ``k4 = k1 l_d / d``, re-evaluated every step; then ``A - B K`` has
trace ``-2 a cos^2(g0)`` and determinant ``k1^2 cos^2(g0) + (w1 - k1 sin(g0))^2 > 0``:
Hurwitz whenever ``cos(g0) != 0``.
"""

from __future__ import annotations

from swarm.model.pair import Relative, Target, errors, feedforward
from swarm.model.xp import SCALAR, Namespace

__all__ = ["Linearized"]


class Linearized:
    """The paper's gain-scheduled linearization-based controller.

    Parameters
    ----------
    a : float or numpy.ndarray
        Design gain, 1/s: the closed loop's poles have real parts summing to ``-2 a cos^2(g0)``.
    d : float
        Offset of the controlled point, m.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.
    """

    def __init__(self, a, d: float, xp: Namespace = SCALAR) -> None:
        self.a, self.d, self.xp = a, d, xp

    def gains(self, rel: Relative, target: Target) -> tuple[float, float]:
        """The scheduled gains ``(k1, k4)``: ``k1 = a cos(g0)`` (1/s), ``k4 = k1 l_d / d`` (1/s)."""
        k1 = self.a * self.xp.cos(rel.theta12 + target.phi)
        return k1, k1 * target.l / self.d

    def __call__(self, rel: Relative, target: Target, active=True) -> tuple[float, float]:
        """Inputs ``(v2, w2)`` (m/s, rad/s); ``active`` is unused (the law keeps no state)."""
        v_ss, w_ss = feedforward(rel, target, self.d, self.xp)
        e1, e2 = errors(rel, target, self.xp)
        k1, k4 = self.gains(rel, target)
        return v_ss - k1 * e1, w_ss - k4 * e2
