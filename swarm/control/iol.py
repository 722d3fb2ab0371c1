"""Input-output linearization for ``l-phi`` (Desai and Kumar; paper Eqs. 6-7, sign corrected).

The outputs are driven along the target dynamics (docs/design.md, ERRATUM on the paper's signs)

    l'   = k1 (l_d - l)
    phi' = k2 (phi_d - phi)

Eq. 3 reads ``[l', phi']^T = f0 + G u`` with

    f0 = [-v1 cos(phi) - w1 d sin(phi),  (v1 sin(phi) - w1 d cos(phi)) / l - w1]
    G  = [[cos g, d sin g], [-sin g / l, d cos g / l]],   g = gamma = theta12 + phi,

and ``det G = d / l``, so ``G^{-1} = [[cos g, -l sin g], [sin g / d, l cos g / d]]``. Writing
the law through this inverse avoids any division by ``cos(gamma)``: it is singular only at
``d = 0`` or ``l = 0``.
"""

from __future__ import annotations

from swarm.model.angles import wrap
from swarm.model.pair import Relative, Target
from swarm.model.xp import SCALAR, Namespace

__all__ = ["invert_l_phi", "IOL"]


def invert_l_phi(rel: Relative, ldot, phidot, d: float,
                 xp: Namespace = SCALAR) -> tuple[float, float]:
    """Follower inputs ``(v2, w2)`` (m/s, rad/s) that give the rates ``(l', phi')`` in Eq. 3."""
    l, phi, th12, v1, w1 = rel
    cp, sp = xp.cos(phi), xp.sin(phi)
    r1 = ldot + v1 * cp + w1 * d * sp
    r2 = phidot - (v1 * sp - w1 * d * cp) / l + w1
    g = th12 + phi
    cg, sg = xp.cos(g), xp.sin(g)
    return cg * r1 - l * sg * r2, (sg * r1 + l * cg * r2) / d


class IOL:
    """Input-output linearizing ``l-phi`` controller.

    Parameters
    ----------
    k1, k2 : float or numpy.ndarray
        Convergence rates of the distance and bearing errors, 1/s (arrays over runs in the
        batch simulator). With exact measurements and no input limits the errors decay as
        ``exp(-k1 t)`` and ``exp(-k2 t)``.
    d : float
        Offset of the controlled point, m.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.
    """

    def __init__(self, k1, k2, d: float, xp: Namespace = SCALAR) -> None:
        self.k1, self.k2, self.d, self.xp = k1, k2, d, xp

    def __call__(self, rel: Relative, target: Target, active=True) -> tuple[float, float]:
        """Inputs ``(v2, w2)`` (m/s, rad/s); ``active`` is unused (the law keeps no state)."""
        e1 = rel.l - target.l
        e2 = wrap(rel.phi - target.phi, self.xp)
        return invert_l_phi(rel, -self.k1 * e1, -self.k2 * e2, self.d, self.xp)
