"""The motion of an ``l-phi`` pair over one held period, and its Jacobian: the model both
EKFs (:mod:`swarm.estimation.ekf` on filterpy, :mod:`swarm.estimation.ekf_batch` over runs)
predict with.

Prediction over one control period ``dt`` with the inputs held (leader ``(v1, w1)``, follower
``(v2, w2)``, and ``theta12`` at the start of the period) is exact: the pair is placed in the
leader's frame, both robots are stepped with the closed-form kinematics of
:func:`swarm.model.unicycle.advance`, and ``(l, phi)`` is read back. The covariance uses the
Jacobian of Eq. 3, ``F = I + dt J`` with

    J = [[0, N], [-N / l^2, -l' / l]],   N = v1 sin(phi) - w1 d cos(phi) - v2 sin(g) + w2 d cos(g),

``g = theta12 + phi``.
"""

from __future__ import annotations

from swarm.model.angles import wrap
from swarm.model.geometry import l_phi, l_phi_rates, relative_step_inputs
from swarm.model.unicycle import Pose, advance
from swarm.model.xp import SCALAR, Namespace

__all__ = ["MIN_RANGE", "propagate", "transition"]

MIN_RANGE = 0.05  # m: a range estimate never goes below this, however noisy the range


def propagate(l, phi, th12, v1, w1, v2, w2, dt: float, d: float,
              xp: Namespace = SCALAR) -> tuple[float, float, float]:
    """Exact ``(l, phi, theta12)`` after ``dt`` s with both robots' inputs held."""
    leader, follower = relative_step_inputs(l, phi, th12, xp)
    leader = Pose(*advance(*leader, v1, w1, dt, d, xp))
    follower = Pose(*advance(*follower, v2, w2, dt, d, xp))
    l1, phi1 = l_phi(leader, follower, xp)
    return l1, phi1, wrap(leader[2] - follower[2], xp)


def transition(l, phi, th12, v1, w1, v2, w2, dt: float, d: float,
               xp: Namespace = SCALAR) -> tuple:
    """Entries ``(f11, f12, f21, f22)`` of ``F = I + dt J`` at ``(l, phi)`` (see the module)."""
    ldot, _ = l_phi_rates(l, phi, th12, v1, w1, v2, w2, d, xp)
    g = th12 + phi
    n = v1 * xp.sin(phi) - w1 * d * xp.cos(phi) - v2 * xp.sin(g) + w2 * d * xp.cos(g)
    return 1.0 + dt * 0.0, dt * n, dt * (-n / (l * l)), 1.0 + dt * (-ldot / l)
