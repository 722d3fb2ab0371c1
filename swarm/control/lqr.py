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

from swarm.model.pair import Relative, Target, errors, feedforward, linearization


def zoh(w1: float, ld: float, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH sampling ``(Ad, Bd)`` of ``e' = A e + B u`` with ``A = [[0, ld w1], [-w1/ld, 0]]``.

    ``A = S (w1 J) S^{-1}`` with ``S = diag(ld, 1)`` and ``J = [[0, 1], [-1, 0]]``, so
    ``expm(A t)`` is a scaled rotation and its integral over the period is closed form.
    """
    th = w1 * dt
    c, s = math.cos(th), math.sin(th)
    if abs(th) > 1e-9:
        # 2 sin^2(th/2) is 1 - cos(th) without the cancellation at small th.
        i_c, i_s = s / w1, 2.0 * math.sin(0.5 * th) ** 2 / w1
    else:
        i_c, i_s = dt, 0.5 * w1 * dt * dt
    ad = np.array([[c, ld * s], [-s / ld, c]])
    integral = np.array([[i_c, ld * i_s], [-i_s / ld, i_c]])
    return ad, integral @ b


def _stable(a11: float, a12: float, a21: float, a22: float) -> bool:
    """Jury test: both eigenvalues of the 2x2 matrix strictly inside the unit circle."""
    tr, det = a11 + a22, a11 * a22 - a12 * a21
    return abs(det) < 1.0 and abs(tr) < 1.0 + det


def _hewer(
    ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray, k: np.ndarray, iters: int = 8
) -> np.ndarray | None:
    """Refine a stabilising gain ``k`` to the DARE optimum; ``None`` if it does not settle.

    Written out for 2x2 in plain floats: numpy's per-call overhead would dominate.
    """
    a11, a12, a21, a22 = ad.ravel().tolist()
    b11, b12, b21, b22 = bd.ravel().tolist()
    q1, q2, r1, r2 = q[0, 0], q[1, 1], r[0, 0], r[1, 1]
    k11, k12, k21, k22 = k.ravel().tolist()
    for _ in range(iters):
        # Closed loop Acl = Ad - Bd K.
        c11 = a11 - (b11 * k11 + b12 * k21)
        c12 = a12 - (b11 * k12 + b12 * k22)
        c21 = a21 - (b21 * k11 + b22 * k21)
        c22 = a22 - (b21 * k12 + b22 * k22)
        if not _stable(c11, c12, c21, c22):
            return None
        # W = Q + K^T R K; solve P = Acl^T P Acl + W for symmetric P = [[p, s], [s, u]].
        w11 = q1 + r1 * k11 * k11 + r2 * k21 * k21
        w12 = r1 * k11 * k12 + r2 * k21 * k22
        w22 = q2 + r1 * k12 * k12 + r2 * k22 * k22
        m = np.array(
            [
                [1.0 - c11 * c11, -2.0 * c11 * c21, -c21 * c21],
                [-c11 * c12, 1.0 - (c11 * c22 + c12 * c21), -c21 * c22],
                [-c12 * c12, -2.0 * c12 * c22, 1.0 - c22 * c22],
            ]
        )
        p, s, u = np.linalg.solve(m, np.array([w11, w12, w22])).tolist()
        # K = (R + Bd^T P Bd)^{-1} Bd^T P Ad.
        pb11, pb12 = p * b11 + s * b21, p * b12 + s * b22  # P Bd
        pb21, pb22 = s * b11 + u * b21, s * b12 + u * b22
        g11 = r1 + b11 * pb11 + b21 * pb21  # R + Bd^T P Bd
        g12 = b11 * pb12 + b21 * pb22
        g22 = r2 + b12 * pb12 + b22 * pb22
        pa11, pa12 = p * a11 + s * a21, p * a12 + s * a22  # P Ad
        pa21, pa22 = s * a11 + u * a21, s * a12 + u * a22
        h11, h12 = b11 * pa11 + b21 * pa21, b11 * pa12 + b21 * pa22  # Bd^T P Ad
        h21, h22 = b12 * pa11 + b22 * pa21, b12 * pa12 + b22 * pa22
        det = g11 * g22 - g12 * g12
        n11, n12 = (g22 * h11 - g12 * h21) / det, (g22 * h12 - g12 * h22) / det
        n21, n22 = (g11 * h21 - g12 * h11) / det, (g11 * h22 - g12 * h12) / det
        change = max(abs(n11 - k11), abs(n12 - k12), abs(n21 - k21), abs(n22 - k22))
        k11, k12, k21, k22 = n11, n12, n21, n22
        if change <= 1e-9 * (1.0 + max(abs(n11), abs(n12), abs(n21), abs(n22))):
            return np.array([[k11, k12], [k21, k22]])
    return None


def dlqr(ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Discrete LQR gain from scipy's Riccati solver."""
    from scipy.linalg import solve_discrete_are  # only when Hewer's iteration cannot start

    p = solve_discrete_are(ad, bd, q, r)
    return np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)


def clqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Continuous LQR gain from scipy's Riccati solver."""
    from scipy.linalg import solve_continuous_are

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
