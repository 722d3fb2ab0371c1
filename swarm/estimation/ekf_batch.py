"""The range-only EKF of :mod:`swarm.estimation.ekf` over arrays of independent runs.

The same filter, written out for ``H = [1, 0]`` so that every quantity is an array over runs
(numpy) or a float; no matrix library call per tick. With state ``x = [l, phi]``, covariance
``P = [[p11, p12], [p12, p22]]``, transition ``F`` (:func:`~swarm.estimation.pairmotion.
transition`), ``Q = diag(q_l, q_phi) dt`` and range variance ``R``, one tick is

    predict:  x = propagate(x, held inputs),        P = F P F^T + Q
    correct:  S = p11 + R,   K = [p11, p12] / S,    y = z - l,   x = x + K y,
              P = (I - K H) P (I - K H)^T + K R K^T            (Joseph form, as filterpy)

then ``l`` is floored at ``MIN_RANGE`` and ``phi`` wrapped; ``NIS = y^2 / S``. The first
update of a run only sets ``x = (max(z, MIN_RANGE), phi0)``. This is filterpy's
``ExtendedKalmanFilter.predict`` then ``update`` term for term (the tests hold the two equal
step by step); filterpy stays the filter of robot processes.
"""

from __future__ import annotations

from swarm.estimation.pairmotion import MIN_RANGE, propagate, transition
from swarm.model.angles import wrap
from swarm.model.xp import SCALAR, Namespace

__all__ = ["BatchEKF"]


class BatchEKF:
    """Range-only EKF of the ``l-phi`` state, each quantity a float or an array over runs.

    Parameters
    ----------
    q : (float, float)
        Process-noise spectral densities of ``l`` (m^2/s) and ``phi`` (rad^2/s).
    p0 : (float, float)
        Initial variances of ``l`` (m^2) and ``phi`` (rad^2).
    r : float
        Range-noise variance, m^2 (a floor of 1e-9 is used below it).
    phi0 : float
        Initial bearing estimate, rad.
    d, dt : float
        Offset of the controlled point (m) and control period (s).
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.

    Notes
    -----
    :meth:`update` and :meth:`applied` take an ``active`` mask: the runs whose follower runs
    its brain at this tick; the others keep their state untouched.
    """

    def __init__(self, q, p0, r, phi0, d: float, dt: float, xp: Namespace = SCALAR) -> None:
        self.xp, self.d, self.dt, self.phi0 = xp, d, dt, phi0
        self.q = (q[0] * dt, q[1] * dt)
        self.r = xp.maximum(r, 1e-9)
        self.p0 = p0
        self.x: tuple | None = None  # (l, phi)
        self.p = (p0[0] + 0.0 * self.r, 0.0 * self.r, p0[1] + 0.0 * self.r)  # p11, p12, p22
        self._started = False
        self._held: tuple | None = None  # theta12, v1, w1 of the last update
        self._u = (0.0, 0.0)
        self.innovation: tuple | None = None  # (y m, NIS) of the last correction

    def update(self, z, theta12, v1, w1, active=True) -> tuple:
        """Predict over the last period (where started), then correct with the range ``z``."""
        xp = self.xp
        first = (xp.maximum(z, MIN_RANGE), self.phi0 + 0.0 * z)
        if self.x is None:
            x, p = first, self.p
        else:
            x, p, self.innovation = self._step(z)
            started = self._started
            x = tuple(xp.where(started, a, b) for a, b in zip(x, first, strict=True))
            p = tuple(xp.where(started, a, b) for a, b in zip(p, self.p, strict=True))
            x = tuple(xp.where(active, a, b) for a, b in zip(x, self.x, strict=True))
            p = tuple(xp.where(active, a, b) for a, b in zip(p, self.p, strict=True))
        self.x, self.p = x, p
        held = (theta12, v1, w1)
        self._held = held if self._held is None else tuple(
            xp.where(active, a, b) for a, b in zip(held, self._held, strict=True))
        self._started = xp.logical_or(self._started, active)
        return x

    def _step(self, z) -> tuple:
        xp = self.xp
        th12, v1, w1 = self._held
        v2, w2 = self._u
        l, phi = self.x
        f11, f12, f21, f22 = transition(l, phi, th12, v1, w1, v2, w2, self.dt, self.d, xp)
        l, phi, _ = propagate(l, phi, th12, v1, w1, v2, w2, self.dt, self.d, xp)
        p11, p12, p22 = self.p
        # F P (P symmetric), then (F P) F^T + Q.
        a11, a12 = f11 * p11 + f12 * p12, f11 * p12 + f12 * p22
        a21, a22 = f21 * p11 + f22 * p12, f21 * p12 + f22 * p22
        p11 = a11 * f11 + a12 * f12 + self.q[0]
        p12, p21 = a11 * f21 + a12 * f22, a21 * f11 + a22 * f12
        p22 = a21 * f21 + a22 * f22 + self.q[1]
        s = p11 + self.r
        si = 1.0 / s
        k1, k2 = p11 * si, p21 * si
        y = z - l
        l, phi = l + k1 * y, phi + k2 * y
        # (I - K H) P (I - K H)^T + K R K^T with I - K H = [[1 - k1, 0], [-k2, 1]].
        c11, c21 = 1.0 - k1, -k2
        b11, b12 = c11 * p11, c11 * p12
        b21, b22 = c21 * p11 + p21, c21 * p12 + p22
        n11 = b11 * c11 + k1 * self.r * k1
        n12 = b11 * c21 + b12 + k1 * self.r * k2
        n22 = b21 * c21 + b22 + k2 * self.r * k2
        nis = xp.where(s > 0, y * y / xp.where(s > 0, s, 1.0), xp.inf)
        x = (xp.maximum(l, MIN_RANGE), wrap(phi, xp))
        return x, (n11, n12, n22), (y, nis)

    def applied(self, v2, w2, active=True) -> None:
        """Record the inputs held over the coming period (m/s, rad/s)."""
        xp = self.xp
        self._u = (xp.where(active, v2, self._u[0]), xp.where(active, w2, self._u[1]))

    @property
    def covariance(self) -> tuple:
        """Current covariance entries ``(p_ll, p_lphi, p_phiphi)``."""
        return self.p
