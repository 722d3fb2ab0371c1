"""Gain-scheduled LQR on the paper's linearization ``(A, B)``.

Each step solves the Riccati equation for the current ``(A, B)`` of
:func:`swarm.control.linearized.linearization` and applies ``u = u_ss - K e``. With
``discrete=True`` (default) the design is made for the sampled plant the controller really
drives: ``(A, B)`` is discretized with a zero-order hold at the control period ``dt``
(:func:`zoh`), and

    K = (R + Bd^T P Bd)^{-1} Bd^T P Ad,   P from the discrete algebraic Riccati equation,

which keeps the loop well damped at low control rates where a continuous design (and the
paper's high-gain schedule) is not. ``discrete=False`` solves the continuous equation,
``K = R^{-1} B^T P``, with scipy.

Costs: ``Q = diag(q_l, q_phi)`` weighs errors in m^2 and rad^2, ``R = diag(r_v, r_w)``
weighs feedback inputs in (m/s)^2 and (rad/s)^2.

Speed: ``(A, B)`` drifts slowly from one step to the next, so the discrete design refines the
previous step's gain with Hewer's iteration (Newton's method on the Riccati equation: a 2x2
Lyapunov solve and a gain update, quadratically convergent from a stabilising gain) and falls
back to scipy's ``solve_discrete_are`` when there is no stabilising previous gain or the
iteration does not settle. This is about ten times faster than calling scipy every step and
gives the same gain to solver precision.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_continuous_are, solve_discrete_are

from swarm.control.linearized import errors, feedforward, linearization
from swarm.control.relative import Relative, Target

_I4 = np.eye(4)


def zoh(w1: float, ld: float, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH sampling ``(Ad, Bd)`` of ``e' = A e + B u`` with ``A = [[0, ld w1], [-w1/ld, 0]]``.

    ``A = S (w1 J) S^{-1}`` with ``S = diag(ld, 1)`` and ``J = [[0, 1], [-1, 0]]``, so
    ``expm(A t)`` is a scaled rotation and its integral over the period is closed form.
    """
    th = w1 * dt
    c, s = math.cos(th), math.sin(th)
    if abs(th) > 1e-9:
        i_c, i_s = s / w1, (1.0 - c) / w1
    else:
        i_c, i_s = dt, 0.5 * w1 * dt * dt
    ad = np.array([[c, ld * s], [-s / ld, c]])
    integral = np.array([[i_c, ld * i_s], [-i_s / ld, i_c]])
    return ad, integral @ b


def _hewer(
    ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray, k: np.ndarray, iters: int = 8
) -> np.ndarray | None:
    """Refine a stabilising gain ``k`` to the DARE optimum; ``None`` if it does not settle."""
    for _ in range(iters):
        acl = ad - bd @ k
        if np.max(np.abs(np.linalg.eigvals(acl))) >= 1.0:
            return None
        w = q + k.T @ r @ k
        p = np.linalg.solve(_I4 - np.kron(acl.T, acl.T), w.reshape(4)).reshape(2, 2)
        k_new = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
        if np.max(np.abs(k_new - k)) <= 1e-9 * (1.0 + np.max(np.abs(k_new))):
            return k_new
        k = k_new
    return None


def dlqr(ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Discrete LQR gain from scipy's Riccati solver."""
    p = solve_discrete_are(ad, bd, q, r)
    return np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)


def clqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Continuous LQR gain from scipy's Riccati solver."""
    p = solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


class LQR:
    """Scheduled LQR ``l-phi`` controller.

    Parameters
    ----------
    q : (float, float)
        State weights on ``l - l_d`` (1/m^2) and ``phi - phi_d`` (1/rad^2).
    r : (float, float)
        Input weights on ``v - v_ss`` (s^2/m^2) and ``w - w_ss`` (s^2/rad^2).
    d : float
        Offset of the controlled point, m.
    dt : float or None
        Control period, s, for the discrete design; ``None`` for the continuous one.
    """

    def __init__(
        self, q: tuple[float, float], r: tuple[float, float], d: float, dt: float | None
    ) -> None:
        self.q, self.r = np.diag(q).astype(float), np.diag(r).astype(float)
        self.d, self.dt = d, dt
        self._k: np.ndarray | None = None

    def gain(self, rel: Relative, target: Target) -> np.ndarray:
        """The 2x2 feedback gain ``K`` at the current operating point."""
        a, b = linearization(rel, target, self.d)
        if self.dt is None:
            return clqr(a, b, self.q, self.r)
        ad, bd = zoh(rel.w1, target.l, b, self.dt)
        k = _hewer(ad, bd, self.q, self.r, self._k) if self._k is not None else None
        if k is None:
            k = dlqr(ad, bd, self.q, self.r)
        self._k = k
        return k

    def __call__(self, rel: Relative, target: Target) -> tuple[float, float]:
        v_ss, w_ss = feedforward(rel, target, self.d)
        e1, e2 = errors(rel, target)
        k = self.gain(rel, target)
        return (
            v_ss - (k[0, 0] * e1 + k[0, 1] * e2),
            w_ss - (k[1, 0] * e1 + k[1, 1] * e2),
        )
