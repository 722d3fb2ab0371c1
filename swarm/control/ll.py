"""Input-output linearization for ``l-l``: follower 3 keeps its distances to leaders 1 and 2.

Each distance ``l_i3`` obeys the ``l'`` equation of its own pair (docs/design.md section 2),

    l_i3' = -v_i cos(phi_i3) - w_i d sin(phi_i3) + v3 cos(g_i3) + w3 d sin(g_i3),
    g_i3 = theta_i - theta3 + phi_i3,

and the targets are ``l_i3' = k_i (l_i3_d - l_i3)``. In the scaled input ``s = (v3, d w3)`` the
equations read ``M s = r`` with unit rows ``M = [[cos g13, sin g13], [cos g23, sin g23]]`` and
``det M = sin(g23 - g13)``: singular when the follower's point is collinear with both leaders.

Away from that (``|det M| >= sigma``) the law is the exact inverse. Closer, it switches to the
damped least-squares solution ``s = M^T (M M^T + lambda^2 I)^{-1} r`` with
``lambda^2 = lambda_max^2 (1 - (det M / sigma)^2)``, which is continuous at the switch,
finite at ``det M = 0`` and bounded by ``|r| / (2 lambda)``; the status then says so.
"""

from __future__ import annotations

from typing import NamedTuple

from swarm.model.xp import SCALAR, Namespace

__all__ = ["OK", "NEAR_SINGULAR", "LeaderLink", "LL"]

OK = "ok"
NEAR_SINGULAR = "near-singular"


class LeaderLink(NamedTuple):
    """One leader of an ``l-l`` follower: distance (m), bearing (rad), gamma (rad), inputs.

    The law uses the angles only through their cosines and sines: they need not be wrapped.
    """

    l: float
    phi: float
    gamma: float
    v: float
    w: float


class LL:
    """``l-l`` controller with a damped inverse near collinearity.

    Parameters
    ----------
    k1, k2 : float
        Convergence rates of the two distance errors, 1/s.
    d : float
        Offset of the controlled point, m.
    sigma : float
        ``|sin(g23 - g13)|`` below which damping starts (dimensionless).
    lam : float
        Largest damping ``lambda_max``, reached at exact collinearity (m/s scale of ``r``).
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.
    """

    def __init__(
        self, k1, k2, d: float, sigma: float = 0.2, lam: float = 0.2, xp: Namespace = SCALAR,
    ) -> None:
        self.k1, self.k2, self.d = k1, k2, d
        self.sigma, self.lam, self.xp = sigma, lam, xp

    def __call__(self, a: LeaderLink, b: LeaderLink, la_d, lb_d) -> tuple[float, float, str]:
        """Inputs ``(v3, w3)`` in m/s and rad/s, and a status (``"ok"`` or ``"near-singular"``).

        With arrays over runs the status is the boolean array *near-singular* instead.
        """
        v, w, near = self.solve(a, b, la_d, lb_d)
        if self.xp is SCALAR:
            return v, w, NEAR_SINGULAR if near else OK
        return v, w, near

    def solve(self, a: LeaderLink, b: LeaderLink, la_d, lb_d):
        """``(v3, w3, near_singular)``: the law, and whether the damped inverse was used."""
        xp, d = self.xp, self.d
        ra = -self.k1 * (a.l - la_d) + a.v * xp.cos(a.phi) + a.w * d * xp.sin(a.phi)
        rb = -self.k2 * (b.l - lb_d) + b.v * xp.cos(b.phi) + b.w * d * xp.sin(b.phi)
        m11, m12 = xp.cos(a.gamma), xp.sin(a.gamma)
        m21, m22 = xp.cos(b.gamma), xp.sin(b.gamma)
        det = m11 * m22 - m12 * m21
        near = xp.abs(det) < self.sigma
        if not xp.any(near):  # away from collinearity everywhere: the exact inverse alone
            return (m22 * ra - m12 * rb) / det, (-m21 * ra + m11 * rb) / det / d, near
        exact = xp.where(near, 1.0, det)  # the exact inverse's divisor, safe where unused
        s1_exact = (m22 * ra - m12 * rb) / exact
        s2_exact = (-m21 * ra + m11 * rb) / exact
        # Zero where the exact inverse applies, so the unused damped solve stays regular there.
        lam2 = xp.where(near, self.lam**2 * (1.0 - (det / self.sigma) ** 2), 0.0)
        # (M M^T + lam2 I) is symmetric positive definite; solve it in closed form.
        p11 = 1.0 + lam2
        p22 = 1.0 + lam2
        p12 = m11 * m21 + m12 * m22
        pdet = p11 * p22 - p12 * p12
        y1 = (p22 * ra - p12 * rb) / pdet
        y2 = (-p12 * ra + p11 * rb) / pdet
        s1 = xp.where(near, m11 * y1 + m21 * y2, s1_exact)
        s2 = xp.where(near, m12 * y1 + m22 * y2, s2_exact)
        return s1, s2 / d, near
