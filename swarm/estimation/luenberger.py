"""The paper's Luenberger observer of the formation error (Sec. 4; its Eq. 20 restored).

With ``e = [l - l_d, phi - phi_d]``, the range error ``y = l_meas - l_d = C e``, ``C = [1, 0]``,
and the linearization ``(A, B)`` of :mod:`swarm.control.linearized`,

    e_hat' = A e_hat + B u0 + H (y - C e_hat),    H = [h1, h2]^T,  h1 > 0,  h2 = w1 / l_d,

where ``u0 = u - u_ss`` is the feedback part of the applied input (the paper's ``-K e_hat``
when no limit is active). The estimation error obeys ``(A - H C)``, whose characteristic
polynomial is ``s^2 + h1 s + w1 (w1 + h2 l_d) = s^2 + h1 s + 2 w1^2`` (Eq. 24): stable for
``w1 != 0`` but with a slow pole ``~ 2 w1^2 / h1``; at ``w1 = 0`` the bearing is unobservable
from range in this linearization.

The continuous observer is discretized exactly with the inputs ``(u0, y)`` held over each
control period (zero-order hold), so at tick ``k`` the estimate uses measurements up to
``k - 1``. The first estimate is ``(l_meas(0), phi_d)``.
"""

from __future__ import annotations

import numpy as np

from swarm.model.pair import Relative, Target, feedforward, linearization


class Luenberger:
    """Paper's observer.

    Parameters
    ----------
    h1 : float
        Output-injection gain on the range error, 1/s.
    target : Target
        Desired formation ``(l_d, phi_d)``: the linearization point.
    d : float
        Offset of the controlled point, m.
    dt : float
        Control period, s.
    """

    def __init__(self, h1: float, target: Target, d: float, dt: float) -> None:
        self.h1, self.target, self.d, self.dt = h1, target, d, dt
        self.e_hat: np.ndarray | None = None
        self._held: tuple[float, float, float, float] | None = None  # y, theta12, v1, w1
        self._u0 = np.zeros(2)
        self.innovation: tuple[float, float | None] | None = None  # (y - C e_hat m, no NIS)

    def update(self, z: float, theta12: float, v1: float, w1: float) -> tuple[float, float]:
        """Advance the estimate to this tick and store ``z`` for the next period."""
        y = z - self.target.l
        if self.e_hat is None:
            self.e_hat = np.array([y, 0.0])
        elif self._held is not None:
            self.e_hat = self._propagate(self.e_hat, *self._held)
            self.innovation = (y - float(self.e_hat[0]), None)
        self._held = (y, theta12, v1, w1)
        return self.target.l + float(self.e_hat[0]), self.target.phi + float(self.e_hat[1])

    def applied(self, v2: float, w2: float) -> None:
        """Record the applied inputs; the observer uses their feedback part ``u - u_ss``."""
        if self._held is None:  # nothing estimated yet: nothing to propagate
            return
        _, th12, v1, w1 = self._held
        v_ss, w_ss = feedforward(Relative(0.0, 0.0, th12, v1, w1), self.target, self.d)
        self._u0 = np.array([v2 - v_ss, w2 - w_ss])

    def _propagate(self, e: np.ndarray, y: float, th12: float, v1: float, w1: float) -> np.ndarray:
        a, b = linearization(Relative(0.0, 0.0, th12, v1, w1), self.target, self.d)
        h = np.array([self.h1, w1 / self.target.l])
        f = a.copy()
        f[:, 0] -= h  # A - H C with C = [1, 0]
        g = np.column_stack([b, h])  # inputs [u0; y]
        phi, gamma = zoh_pair(f, g, self.dt)
        return phi @ e + gamma @ np.array([self._u0[0], self._u0[1], y])


def zoh_pair(f: np.ndarray, g: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(expm(F dt), integral_0^dt expm(F s) ds G)``: exact ZOH sampling of ``x' = F x + G u``.

    Summed as the power series of the augmented matrix ``[[F, G], [0, 0]] dt``, which converges
    fast here (``|F dt| <= h1 dt``, a tenth or less at the rates used) and costs far less than
    scipy's general ``expm``; larger ``|F dt|`` falls back to ``expm``.
    """
    n, m = g.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = f * dt
    block[:n, n:] = g * dt
    if np.abs(block).sum(axis=1).max() > 0.5:
        from scipy.linalg import expm  # rarely: the series is cheaper and enough

        full = expm(block)
    else:
        full = np.eye(n + m)
        term = np.eye(n + m)
        for k in range(1, 30):
            term = term @ block / k
            full = full + term
            if np.abs(term).max() < 1e-17:
                break
    return full[:n, :n], full[:n, n:]
