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
Lyapunov solve and a gain update, quadratically convergent from a stabilising gain). Where
there is no stabilising previous gain (the first step, or an operating point that moved far),
the equation is solved afresh by the structure-preserving doubling algorithm (:func:`doubling`),
which needs no starting gain. Both are written out on the 2x2 entries, so they run on floats in
a robot and on arrays over thousands of runs in the batch simulator alike; scipy's
``solve_discrete_are`` (a QZ decomposition per system, about 0.3 ms for a 2x2) is their oracle
in the tests, and calling it run by run was what a batch spent most of its time on when many
runs lost their stabilising gain at once (diverging Monte-Carlo seeds).
"""

from __future__ import annotations

import math

import numpy as np

from swarm.model.pair import Relative, Target, errors, feedforward, linear_terms
from swarm.model.xp import SCALAR, Namespace

__all__ = ["zoh_terms", "zoh", "hewer", "doubling", "clqr", "LQR"]


def zoh_terms(w1, ld, b: tuple, dt: float, xp: Namespace = SCALAR) -> tuple[tuple, tuple]:
    """Exact ZOH sampling of ``e' = A e + B u`` with ``A = [[0, ld w1], [-w1/ld, 0]]``, as
    entries: ``((ad11, ad12, ad21, ad22), (bd11, bd12, bd21, bd22))`` from ``b = (b11, b12,
    b21, b22)``.

    ``A = S (w1 J) S^{-1}`` with ``S = diag(ld, 1)`` and ``J = [[0, 1], [-1, 0]]``, so
    ``expm(A t)`` is a scaled rotation and its integral over the period is closed form.
    """
    th = w1 * dt
    c, s = xp.cos(th), xp.sin(th)
    turning = xp.abs(th) > 1e-9
    w_safe = xp.where(turning, w1, 1.0)
    # 2 sin^2(th/2) is 1 - cos(th) without the cancellation at small th.
    i_c = xp.where(turning, s / w_safe, dt)
    i_s = xp.where(turning, 2.0 * xp.sin(0.5 * th) ** 2 / w_safe, 0.5 * w1 * dt * dt)
    b11, b12, b21, b22 = b
    n11, n12, n21, n22 = i_c, ld * i_s, -i_s / ld, i_c
    bd = (n11 * b11 + n12 * b21, n11 * b12 + n12 * b22,
          n21 * b11 + n22 * b21, n21 * b12 + n22 * b22)
    return (c, ld * s, -s / ld, c), bd


def zoh(w1: float, ld: float, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`zoh_terms` as matrices: ``(Ad, Bd)`` from the 2x2 ``B``."""
    ad, bd = zoh_terms(w1, ld, tuple(np.asarray(b, dtype=float).ravel().tolist()), dt)
    return np.array(ad).reshape(2, 2), np.array(bd).reshape(2, 2)


def _stable(a11, a12, a21, a22, xp: Namespace = SCALAR):
    """Jury test: both eigenvalues of the 2x2 matrix strictly inside the unit circle."""
    tr, det = a11 + a22, a11 * a22 - a12 * a21
    return xp.logical_and(xp.abs(det) < 1.0, xp.abs(tr) < 1.0 + det)


def _solve3(m: tuple, w: tuple) -> tuple:
    """Cramer's rule for the 3x3 system ``m x = w`` (``m`` row-major, nine entries)."""
    a, b, c, d, e, f, g, h, i = m
    co1, co2, co3 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co1 + b * co2 + c * co3
    w1, w2, w3 = w
    x1 = (w1 * co1 + b * (f * w3 - w2 * i) + c * (w2 * h - e * w3)) / det
    x2 = (a * (w2 * i - f * w3) + w1 * co2 + c * (d * w3 - w2 * g)) / det
    x3 = (a * (e * w3 - w2 * h) + b * (w2 * g - d * w3) + w1 * co3) / det
    return x1, x2, x3


def hewer(ad: tuple, bd: tuple, q: tuple, r: tuple, k: tuple, iters: int = 8,
          xp: Namespace = SCALAR) -> tuple[tuple, object]:
    """Refine a stabilising gain ``k`` to the DARE optimum by Hewer's iteration.

    All matrices as row-major entries (``ad``, ``bd``, ``k``: four; ``q``, ``r``: the two
    diagonal weights). Returns ``(k, ok)``: the refined gain and whether the iteration settled
    (``False`` if a gain on the way was not stabilising or ``iters`` did not suffice; then ``k``
    is not to be used). With arrays over runs, each run stops at its own convergence, so a run
    gives the same gain in any batch.
    """
    a11, a12, a21, a22 = ad
    b11, b12, b21, b22 = bd
    q1, q2 = q
    r1, r2 = r
    k11, k12, k21, k22 = k
    active, ok = True, False
    if xp is not SCALAR:
        active = np.ones(np.broadcast(a11, k11).shape, dtype=bool)
        ok = np.zeros_like(active)
    for _ in range(iters):
        # Closed loop Acl = Ad - Bd K.
        c11 = a11 - (b11 * k11 + b12 * k21)
        c12 = a12 - (b11 * k12 + b12 * k22)
        c21 = a21 - (b21 * k11 + b22 * k21)
        c22 = a22 - (b21 * k12 + b22 * k22)
        active = xp.logical_and(active, _stable(c11, c12, c21, c22, xp))
        if not xp.any(active):
            break
        # W = Q + K^T R K; solve P = Acl^T P Acl + W for symmetric P = [[p, s], [s, u]].
        w11 = q1 + r1 * k11 * k11 + r2 * k21 * k21
        w12 = r1 * k11 * k12 + r2 * k21 * k22
        w22 = q2 + r1 * k12 * k12 + r2 * k22 * k22
        p, s, u = _solve3(
            (1.0 - c11 * c11, -2.0 * c11 * c21, -c21 * c21,
             -c11 * c12, 1.0 - (c11 * c22 + c12 * c21), -c21 * c22,
             -c12 * c12, -2.0 * c12 * c22, 1.0 - c22 * c22),
            (w11, w12, w22))
        n11, n12, n21, n22 = _gain(p, s, u, ad, bd, r)  # K = (R + Bd^T P Bd)^{-1} Bd^T P Ad
        change = xp.maximum(xp.maximum(xp.abs(n11 - k11), xp.abs(n12 - k12)),
                            xp.maximum(xp.abs(n21 - k21), xp.abs(n22 - k22)))
        size = xp.maximum(xp.maximum(xp.abs(n11), xp.abs(n12)),
                          xp.maximum(xp.abs(n21), xp.abs(n22)))
        k11, k12 = xp.where(active, n11, k11), xp.where(active, n12, k12)
        k21, k22 = xp.where(active, n21, k21), xp.where(active, n22, k22)
        settled = xp.logical_and(active, change <= 1e-9 * (1.0 + size))
        ok = xp.logical_or(ok, settled)
        active = xp.logical_and(active, xp.logical_not(settled))
        if not xp.any(active):
            break
    return (k11, k12, k21, k22), ok


def _gain(p, s, u, ad: tuple, bd: tuple, r: tuple) -> tuple:
    """``K = (R + Bd^T P Bd)^{-1} Bd^T P Ad`` for the symmetric ``P = [[p, s], [s, u]]``."""
    a11, a12, a21, a22 = ad
    b11, b12, b21, b22 = bd
    r1, r2 = r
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
    return ((g22 * h11 - g12 * h21) / det, (g22 * h12 - g12 * h22) / det,
            (g11 * h21 - g12 * h11) / det, (g11 * h22 - g12 * h12) / det)


def doubling(ad: tuple, bd: tuple, q: tuple, r: tuple, iters: int = 60,
             xp: Namespace = SCALAR) -> tuple[tuple, object]:
    """The discrete LQR gain from scratch, by the structure-preserving doubling algorithm.

    For ``P = Ad^T P Ad - Ad^T P Bd (R + Bd^T P Bd)^{-1} Bd^T P Ad + Q`` (Chu, Fan and Lin,
    *Linear Algebra Appl.* 396, 2005): from ``A_0 = Ad``, ``G_0 = Bd R^{-1} Bd^T``, ``H_0 = Q``,

        W_k = I + G_k H_k,
        A_{k+1} = A_k W_k^{-1} A_k,
        G_{k+1} = G_k + A_k W_k^{-1} G_k A_k^T,
        H_{k+1} = H_k + A_k^T H_k W_k^{-1} A_k,

    ``H_k`` converges quadratically to the stabilising ``P`` when ``(Ad, Bd)`` is
    stabilisable and ``Q > 0`` (here ``Bd`` is invertible for ``l, d > 0``). Each iterate
    doubles the horizon of the Riccati recursion, so a slow closed loop (poles near 1 at high
    rates) costs a few more iterations, not thousands. Entries and returns as :func:`hewer`:
    ``(k, ok)`` with ``ok`` False where ``iters`` did not settle or the numbers are not
    finite; each run stops at its own convergence, so it gives the same gain in any batch.
    """
    a11, a12, a21, a22 = ad
    b11, b12, b21, b22 = bd
    q1, q2 = q
    r1, r2 = r
    g11 = b11 * b11 / r1 + b12 * b12 / r2  # G = Bd R^{-1} Bd^T, symmetric
    g12 = b11 * b21 / r1 + b12 * b22 / r2
    g22 = b21 * b21 / r1 + b22 * b22 / r2
    h11, h12, h22 = q1 + 0.0 * g11, 0.0 * g11, q2 + 0.0 * g11  # H = Q, symmetric
    active, ok = True, False
    if xp is not SCALAR:
        active = np.ones(np.broadcast(a11, b11, q1, r1).shape, dtype=bool)
        ok = np.zeros_like(active)
    for _ in range(iters):
        # W^{-1} = adj(W) / det(W), W = I + G H.
        w11, w12 = 1.0 + g11 * h11 + g12 * h12, g11 * h12 + g12 * h22
        w21, w22 = g12 * h11 + g22 * h12, 1.0 + g12 * h12 + g22 * h22
        det = w11 * w22 - w12 * w21
        v11, v12, v21, v22 = w22 / det, -w12 / det, -w21 / det, w11 / det
        x11, x12 = v11 * a11 + v12 * a21, v11 * a12 + v12 * a22  # X = W^{-1} A
        x21, x22 = v21 * a11 + v22 * a21, v21 * a12 + v22 * a22
        y11, y12 = v11 * g11 + v12 * g12, v11 * g12 + v12 * g22  # Y = W^{-1} G
        y21, y22 = v21 * g11 + v22 * g12, v21 * g12 + v22 * g22
        # A Y A^T and A^T H X, symmetrised (symmetric in exact arithmetic).
        ay11, ay12 = a11 * y11 + a12 * y21, a11 * y12 + a12 * y22
        ay21, ay22 = a21 * y11 + a22 * y21, a21 * y12 + a22 * y22
        ng11 = g11 + ay11 * a11 + ay12 * a12
        ng12 = g12 + 0.5 * (ay11 * a21 + ay12 * a22 + ay21 * a11 + ay22 * a12)
        ng22 = g22 + ay21 * a21 + ay22 * a22
        hx11, hx12 = h11 * x11 + h12 * x21, h11 * x12 + h12 * x22
        hx21, hx22 = h12 * x11 + h22 * x21, h12 * x12 + h22 * x22
        nh11 = h11 + a11 * hx11 + a21 * hx21
        nh12 = h12 + 0.5 * (a11 * hx12 + a21 * hx22 + a12 * hx11 + a22 * hx21)
        nh22 = h22 + a12 * hx12 + a22 * hx22
        na11, na12 = a11 * x11 + a12 * x21, a11 * x12 + a12 * x22
        na21, na22 = a21 * x11 + a22 * x21, a21 * x12 + a22 * x22
        change = xp.maximum(xp.maximum(xp.abs(nh11 - h11), xp.abs(nh12 - h12)),
                            xp.abs(nh22 - h22))
        size = xp.maximum(xp.maximum(xp.abs(nh11), xp.abs(nh12)), xp.abs(nh22))
        a11, a12 = xp.where(active, na11, a11), xp.where(active, na12, a12)
        a21, a22 = xp.where(active, na21, a21), xp.where(active, na22, a22)
        g11, g12, g22 = (xp.where(active, n, o) for n, o in
                         ((ng11, g11), (ng12, g12), (ng22, g22)))
        h11, h12, h22 = (xp.where(active, n, o) for n, o in
                         ((nh11, h11), (nh12, h12), (nh22, h22)))
        settled = xp.logical_and(active, change <= 1e-13 * (1.0 + size))
        ok = xp.logical_or(ok, settled)
        active = xp.logical_and(active, xp.logical_not(settled))
        if not xp.any(active):
            break
    k = _gain(h11, h12, h22, ad, bd, r)
    finite = xp.isfinite(k[0] + k[1] + k[2] + k[3])
    return k, xp.logical_and(ok, finite)


def clqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Continuous LQR gain from scipy's Riccati solver."""
    from scipy.linalg import solve_continuous_are

    p = solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


def _matrix(entries: tuple, i=None, shape=None) -> np.ndarray:
    """A 2x2 matrix of four entries: floats, or run ``i`` of entries over runs of ``shape``."""
    if i is None:
        return np.array(entries, dtype=float).reshape(2, 2)
    return np.array([np.broadcast_to(e, shape)[i] for e in entries], dtype=float).reshape(2, 2)


class LQR:
    """Scheduled LQR ``l-phi`` controller.

    Parameters
    ----------
    q : (float, float)
        State weights on ``l - l_d`` (1/m^2) and ``phi - phi_d`` (1/rad^2); each may be an
        array over runs.
    r : (float, float)
        Input weights on ``v - v_ss`` (s^2/m^2) and ``w - w_ss`` (s^2/rad^2); likewise.
    d : float
        Offset of the controlled point, m.
    dt : float or None
        Control period, s, for the discrete design; ``None`` for the continuous one.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs (then
        the scipy fallbacks run run by run).
    """

    def __init__(self, q, r, d: float, dt: float | None, xp: Namespace = SCALAR) -> None:
        self.q, self.r = tuple(q), tuple(r)
        self.d, self.dt, self.xp = d, dt, xp
        self._k: tuple | None = None

    def _weights(self, i=None) -> tuple[np.ndarray, np.ndarray]:
        def pick(x):
            return float(x if i is None else np.broadcast_to(x, self._shape)[i])

        return (np.diag([pick(self.q[0]), pick(self.q[1])]),
                np.diag([pick(self.r[0]), pick(self.r[1])]))

    def gain_terms(self, rel: Relative, target: Target, active=True) -> tuple:
        """The feedback gain ``K`` at the current operating point, as entries
        ``(k11, k12, k21, k22)``.

        Over runs, only the ``active`` ones (whose follower runs its brain) design a gain and
        keep it as the next tick's starting point; the others keep theirs.
        """
        xp = self.xp
        a12, a21, b11, b12, b21, b22 = linear_terms(rel, target, self.d, xp)
        b = (b11, b12, b21, b22)
        if xp is not SCALAR:
            self._shape = np.broadcast(rel.l, rel.w1).shape
        if self.dt is None:
            shape = getattr(self, "_shape", None)
            return self._per_run(lambda i: clqr(_matrix((0.0, a12, a21, 0.0), i, shape),
                                                _matrix(b, i, shape), *self._weights(i)),
                                 active)
        ad, bd = zoh_terms(rel.w1, target.l, b, self.dt, xp)
        if xp is SCALAR:
            k, ok = hewer(ad, bd, self.q, self.r, self._k) if self._k else (None, False)
            if not ok:
                k, ok = doubling(ad, bd, self.q, self.r)
            self._k = k if ok else None  # no gain: the law's inputs are NaN, the robot brakes
            return k if ok else (math.nan,) * 4
        prev = self._k or tuple(np.full(self._shape, np.nan) for _ in range(4))
        k, ok = hewer(ad, bd, self.q, self.r, prev, xp=np)  # a NaN start is not stabilising
        k = tuple(np.array(np.broadcast_to(e, self._shape), dtype=float) for e in k)
        afresh = np.flatnonzero(~ok & active)
        if afresh.size:
            def pick(entries):
                return tuple(np.broadcast_to(e, self._shape)[afresh] for e in entries)

            fresh, fine = doubling(pick(ad), pick(bd), pick(self.q), pick(self.r), xp=np)
            for e, value in zip(k, fresh, strict=True):
                e[afresh] = np.where(fine, value, np.nan)
        self._k = tuple(np.where(active, new, old) for new, old in zip(k, prev, strict=True))
        return k

    def _per_run(self, solve, active=True) -> tuple:
        if self.xp is SCALAR:
            return tuple(solve(None).ravel().tolist())
        out = tuple(np.full(self._shape, np.nan) for _ in range(4))
        for i in np.flatnonzero(np.broadcast_to(active, self._shape)):
            try:
                ki = solve(i).ravel()
            except (ValueError, np.linalg.LinAlgError):
                continue  # a diverged run's non-finite operating point
            for e, value in zip(out, ki, strict=True):
                e[i] = value
        return out

    def gain(self, rel: Relative, target: Target) -> np.ndarray:
        """The 2x2 feedback gain ``K`` at the current operating point (floats)."""
        return _matrix(self.gain_terms(rel, target))

    def __call__(self, rel: Relative, target: Target, active=True) -> tuple[float, float]:
        v_ss, w_ss = feedforward(rel, target, self.d, self.xp)
        e1, e2 = errors(rel, target, self.xp)
        k11, k12, k21, k22 = self.gain_terms(rel, target, active)
        return v_ss - (k11 * e1 + k12 * e2), w_ss - (k21 * e1 + k22 * e2)

