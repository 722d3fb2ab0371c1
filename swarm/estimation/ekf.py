"""Extended Kalman filter of ``(l, phi)`` from range, on the nonlinear model (Eq. 3).

State ``x = [l, phi]`` (m, rad); measurement ``z = l + n``, ``n ~ N(0, R)``, ``H = [1, 0]``.

Prediction is exact and the covariance is carried through the Jacobian of Eq. 3
(:mod:`swarm.estimation.pairmotion`), with ``Q = diag(q_l, q_phi) dt``. Each correction
leaves its innovation ``y = z - l_pred`` and normalized innovation squared ``NIS = y^2 / S``,
``S = P_ll + R``, in :attr:`EKF.innovation`: a consistent filter's NIS is chi-square with one
degree of freedom. Built on filterpy's ``ExtendedKalmanFilter``; ``predict()`` then
``update()`` (its ``predict_update`` has a known Jacobian bug). The first estimate is
``(l_meas(0), phi_d)`` with covariance ``diag(p0)``; the range estimate is kept at or above
``MIN_RANGE`` (a noisy first range can be negative, and a negative ``l`` would reflect the
state to ``(|l|, phi - pi)`` at the first propagation).

This is the ``kind = "ekf"`` estimator of robot processes; the batch simulator runs the same
equations over arrays of runs (:class:`swarm.estimation.ekf_batch.BatchEKF`), held equal to
this one step by step by the tests.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from swarm.estimation.pairmotion import MIN_RANGE, propagate, transition
from swarm.model.angles import wrap

__all__ = ["EKF", "MIN_RANGE", "propagate"]

_H = np.array([[1.0, 0.0]])


class _PairEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the exact nonlinear state propagation of :func:`propagate`."""

    x: np.ndarray  # filterpy's state (2x1), which its untyped base class sets

    def predict_x(self, u: np.ndarray) -> None:  # noqa: D102 - filterpy's hook
        th12, v1, w1, v2, w2, dt, d = u
        l1, phi1, _ = propagate(self.x[0, 0], self.x[1, 0], th12, v1, w1, v2, w2, dt, d)
        self.x = np.array([[l1], [phi1]])


class EKF:
    """Range-only EKF of the ``l-phi`` state.

    Parameters
    ----------
    q : (float, float)
        Process-noise spectral densities of ``l`` (m^2/s) and ``phi`` (rad^2/s).
    p0 : (float, float)
        Initial variances of ``l`` (m^2) and ``phi`` (rad^2).
    r : float
        Range-noise variance, m^2 (a small floor is used when it is 0).
    phi0 : float
        Initial bearing estimate, rad (the desired bearing ``phi_d`` when nothing is known).
    d, dt : float
        Offset of the controlled point (m) and control period (s).
    """

    def __init__(
        self,
        q: tuple[float, float],
        p0: tuple[float, float],
        r: float,
        phi0: float,
        d: float,
        dt: float,
    ) -> None:
        self.d, self.dt, self.phi0 = d, dt, phi0
        self.kf = _PairEKF(dim_x=2, dim_z=1)
        self.kf.Q = np.diag(q) * dt
        self.kf.R = np.array([[max(r, 1e-9)]])
        self.kf.P = np.diag(p0).astype(float)
        self._started = False
        self.innovation: tuple[float, float | None] | None = None  # (y m, NIS) of the last update
        self._held: tuple[float, float, float] | None = None  # theta12, v1, w1
        self._u = (0.0, 0.0)

    def update(self, z: float, theta12: float, v1: float, w1: float,
               active: bool = True) -> tuple[float, float]:
        """Predict over the last period (if any), then correct with the range ``z`` (m).

        ``active`` is for the interface of the batch filters; a robot's filter is always.
        """
        kf = self.kf
        if not self._started:
            kf.x = np.array([[max(z, MIN_RANGE)], [self.phi0]])
            self._started = True
        else:
            assert self._held is not None
            th12, hv1, hw1 = self._held
            l, phi = float(kf.x[0, 0]), float(kf.x[1, 0])
            kf.F = np.array(transition(l, phi, th12, hv1, hw1, *self._u, self.dt, self.d)
                            ).reshape(2, 2)
            kf.predict(u=np.array([th12, hv1, hw1, *self._u, self.dt, self.d]))
            kf.update(np.array([[z]]), lambda x: _H, lambda x: x[:1])
            y, var = float(kf.y[0, 0]), float(kf.S[0, 0])
            self.innovation = (y, y * y / var if var > 0 else None)
            kf.x[0, 0] = max(kf.x[0, 0], MIN_RANGE)
            kf.x[1, 0] = wrap(kf.x[1, 0])
        self._held = (theta12, v1, w1)
        return float(kf.x[0, 0]), float(kf.x[1, 0])

    def applied(self, v2: float, w2: float, active: bool = True) -> None:
        """Record the inputs held over the coming period (m/s, rad/s)."""
        self._u = (v2, w2)

    @property
    def covariance(self) -> np.ndarray:
        """Current 2x2 covariance of ``(l, phi)``."""
        return self.kf.P.copy()
