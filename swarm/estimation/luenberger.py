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

import bisect

import numpy as np

from swarm.model.pair import Relative, Target, feedforward, linear_terms
from swarm.model.xp import SCALAR, Namespace

__all__ = ["Luenberger", "zoh_pair"]

SERIES_LIMIT = 0.5  # largest row sum of |[F, G] dt| for which the power series is used


class Luenberger:
    """Paper's observer.

    Parameters
    ----------
    h1 : float or numpy.ndarray
        Output-injection gain on the range error, 1/s.
    target : Target
        Desired formation ``(l_d, phi_d)``: the linearization point.
    d : float
        Offset of the controlled point, m.
    dt : float
        Control period, s.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.

    Notes
    -----
    With arrays over runs, :meth:`update` and :meth:`applied` take an ``active`` mask: the
    runs whose follower runs its brain at this tick; the others keep their state untouched.
    """

    def __init__(self, h1, target: Target, d: float, dt: float, xp: Namespace = SCALAR) -> None:
        self.h1, self.target, self.d, self.dt, self.xp = h1, target, d, dt, xp
        self.e_hat = None  # (e1, e2): m, rad; indexable
        self._held: tuple | None = None  # y, theta12, v1, w1 of the last update
        self._started = False  # per run with arrays
        self._u0 = (0.0, 0.0)
        self.innovation: tuple[float, float | None] | None = None  # (y - C e_hat m, no NIS)

    def update(self, z, theta12, v1, w1, active=True) -> tuple[float, float]:
        """Advance the estimate to this tick and store ``z`` for the next period."""
        xp, target = self.xp, self.target
        y = z - target.l
        if self.e_hat is None:  # the very first update of any run
            e1, e2 = y, 0.0 * y
        else:
            p1, p2 = self._propagate(self.e_hat, *self._held)
            e1 = xp.where(self._started, p1, y)
            e2 = xp.where(self._started, p2, 0.0)
            old1, old2 = self.e_hat[0], self.e_hat[1]
            self.innovation = (y - p1, None)
            e1, e2 = xp.where(active, e1, old1), xp.where(active, e2, old2)
        self.e_hat = (e1, e2)
        if self._held is None:
            self._held = (y, theta12, v1, w1)
        else:
            self._held = tuple(xp.where(active, new, old)
                               for new, old in zip((y, theta12, v1, w1), self._held, strict=True))
        self._started = xp.logical_or(self._started, active)
        return target.l + e1, target.phi + e2

    def applied(self, v2, w2, active=True) -> None:
        """Record the applied inputs; the observer uses their feedback part ``u - u_ss``."""
        if self._held is None:  # nothing estimated yet: nothing to propagate
            return
        xp = self.xp
        _, th12, v1, w1 = self._held
        v_ss, w_ss = feedforward(Relative(0.0, 0.0, th12, v1, w1), self.target, self.d, xp)
        self._u0 = (xp.where(active, v2 - v_ss, self._u0[0]),
                    xp.where(active, w2 - w_ss, self._u0[1]))

    def _propagate(self, e, y, th12, v1, w1) -> tuple:
        xp = self.xp
        a12, a21, b11, b12, b21, b22 = linear_terms(
            Relative(0.0, 0.0, th12, v1, w1), self.target, self.d, xp)
        h1, h2 = self.h1 + 0.0 * w1, w1 / self.target.l
        f = (-h1, a12, a21 - h2, 0.0 * w1)  # A - H C with C = [1, 0]
        g = ((b11, b12, h1), (b21, b22, h2))  # inputs [u0; y]
        phi, gamma = zoh_pair(f, g, self.dt, xp)
        u = (self._u0[0], self._u0[1], y)
        e1, e2 = e[0], e[1]
        return (phi[0] * e1 + phi[1] * e2 + sum(gamma[0][j] * u[j] for j in range(3)),
                phi[2] * e1 + phi[3] * e2 + sum(gamma[1][j] * u[j] for j in range(3)))


def _degrees(limit: float = SERIES_LIMIT, tol: float = 5e-18, most: int = 40) -> list[float]:
    """``r_n``, ``n = 1, 2, ...``: the largest norm for which ``n`` Horner levels sum
    ``Psi = sum_k M^k / (k + 1)!`` to ``tol`` (the first term left out, ``r^(n+1) / (n+2)!``,
    below ``tol``), until ``r_n`` passes ``limit``."""
    out, fact = [], 2.0  # (n + 2)! at n = 0
    for n in range(1, most):
        fact *= n + 2
        out.append((tol * fact) ** (1.0 / (n + 1)))
        if out[-1] > limit:
            break
    return out


DEGREES = np.array(_degrees())
_DEGREES = DEGREES.tolist()  # for bisect on floats
# Horner's factors 1/(j + 1), j = n .. 1, for each degree n: made once, not at every tick.
_FACTORS = [[1.0 / (j + 1) for j in range(n, 0, -1)] for n in range(len(_DEGREES) + 2)]


def zoh_pair(f: tuple, g: tuple, dt: float, xp: Namespace = SCALAR) -> tuple[tuple, tuple]:
    """``(expm(F dt), integral_0^dt expm(F s) ds G)``: exact ZOH sampling of ``x' = F x + G u``.

    ``F`` is 2x2 (four entries, row-major), ``G`` 2x3 (two rows of three); the results come
    back the same way. With ``M = F dt``,

        Psi = sum_k M^k / (k + 1)!,   expm(F dt) = I + M Psi,   Gamma = Psi G dt,

    ``Psi`` summed by Horner's rule, ``Psi = I + M/2 (I + M/3 (I + ... (I + M/(n+1))))``, to the
    degree ``n`` that the run's own norm ``r`` (largest row sum of ``|[M, G dt]|``) needs
    (:data:`DEGREES`): ``r`` is a tenth or less at the rates used, about ten levels. Each run
    sums exactly its own levels (the others hold the identity), so a run gives the same result
    in any batch. Larger ``r`` than :data:`SERIES_LIMIT` falls back to scipy's ``expm`` of the
    augmented matrix (run by run over arrays).
    """
    m11, m12, m21, m22 = (x * dt for x in f)
    g1, g2 = tuple(x * dt for x in g[0]), tuple(x * dt for x in g[1])
    rows = xp.maximum(xp.abs(m11) + xp.abs(m12) + sum(xp.abs(x) for x in g1),
                      xp.abs(m21) + xp.abs(m22) + sum(xp.abs(x) for x in g2))
    finite = xp.where(rows <= SERIES_LIMIT, rows, 0.0)  # the rest: expm below
    if xp is SCALAR:
        coef = _FACTORS[1 + bisect.bisect_left(_DEGREES, finite)]
    else:
        degree = 1 + np.searchsorted(DEGREES, finite)
        top = int(degree.max(initial=1))
        # Level j's factor 1/(j + 1) for the runs that sum it, 0 for the others: a level of
        # factor 0 leaves the identity it is given as it is, up to the sign of its zeros, so
        # each run sums its own levels without a select per level. A zero's sign changes no
        # other value here (no division), and the results' zeros are made +0 below: a run
        # gives the same bits in any batch.
        js = np.arange(top, 0, -1).reshape((top,) + (1,) * degree.ndim)
        coef = np.where(degree >= js, 1.0 / (js + 1.0), 0.0)
    x11, x12, x21, x22 = 1.0, 0.0, 0.0, 1.0
    for c in coef:
        x11, x12, x21, x22 = (1.0 + c * (m11 * x11 + m12 * x21), c * (m11 * x12 + m12 * x22),
                              c * (m21 * x11 + m22 * x21), 1.0 + c * (m21 * x12 + m22 * x22))
    phi = (1.0 + m11 * x11 + m12 * x21, m11 * x12 + m12 * x22,
           m21 * x11 + m22 * x21, 1.0 + m21 * x12 + m22 * x22)
    gamma = (tuple(x11 * g1[j] + x12 * g2[j] for j in range(3)),
             tuple(x21 * g1[j] + x22 * g2[j] for j in range(3)))
    if xp is not SCALAR:  # -0.0 + 0.0 is +0.0; any other value is left as it is
        phi = tuple(e + 0.0 for e in phi)
        gamma = tuple(tuple(e + 0.0 for e in row) for row in gamma)
    if xp.all(rows <= SERIES_LIMIT):
        return phi, gamma
    return _expm_fallback(m11, m12, m21, m22, g1, g2, rows, phi, gamma, xp)


def _expm_fallback(f11, f12, f21, f22, g1, g2, rows, phi, gamma, xp):
    """scipy's ``expm`` of the augmented matrix for the runs the series does not suit."""
    from scipy.linalg import expm  # rarely: the series is cheaper and enough

    def block(i):
        def at(x):
            return x if i is None else np.broadcast_to(x, np.shape(rows))[i]

        m = np.zeros((5, 5))
        m[0, :2], m[1, :2] = (at(f11), at(f12)), (at(f21), at(f22))
        m[0, 2:], m[1, 2:] = [at(x) for x in g1], [at(x) for x in g2]
        return expm(m)

    if xp is SCALAR:
        full = block(None)
        return (tuple(full[:2, :2].ravel().tolist()),
                (tuple(full[0, 2:].tolist()), tuple(full[1, 2:].tolist())))
    shape = np.shape(rows)
    phi = [np.array(np.broadcast_to(x, shape), dtype=float) for x in phi]
    gamma = [[np.array(np.broadcast_to(x, shape), dtype=float) for x in row] for row in gamma]
    for i in np.flatnonzero(~(rows <= SERIES_LIMIT)):
        if not np.isfinite(rows[i]):  # a diverged run: NaN, whatever shares its batch
            for e in (*phi, *gamma[0], *gamma[1]):
                e[i] = np.nan
            continue
        full = block(i)
        for j, value in enumerate(full[:2, :2].ravel()):
            phi[j][i] = value
        for r in range(2):
            for j in range(3):
                gamma[r][j][i] = full[r, 2 + j]
    return tuple(phi), (tuple(gamma[0]), tuple(gamma[1]))
