"""The interface shared by every bearing estimator.

An ``l-phi`` follower that cannot measure the bearing ``phi`` measures the range ``l`` (with
noise) and knows ``theta12`` and the leader's inputs ``(v1, w1)`` (by communication). Each
control tick it calls, in this order,

1. ``update(z, theta12, v1, w1)`` with the tick's range measurement ``z`` (m); it returns the
   estimate ``(l_hat, phi_hat)`` (m, rad) the controller uses at this tick;
2. ``applied(v2, w2)`` with the inputs actually applied (after saturation) until the next tick,
   so the next ``update`` can propagate the model over the held step.

Over arrays of runs (the batch simulator) both take an ``active`` mask: the runs whose brain
runs at this tick; the others' state stays as it was.

After ``update``, ``innovation`` is the range residual of that update and its normalized square,
``(y, y^2 / S)`` with ``S`` the innovation variance (m, dimensionless), for a filter that has a
covariance (the EKF); ``(y, None)`` for one that has not (Luenberger); ``None`` before the
first correction. A consistent filter's NIS has mean 1 (chi-square, one degree of freedom).
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["BearingEstimator"]


class BearingEstimator(Protocol):
    """Estimator of ``(l, phi)`` from range measurements; see the module docstring."""

    def update(self, z: float, theta12: float, v1: float, w1: float,
               active: bool = True) -> tuple[float, float]: ...

    def applied(self, v2: float, w2: float, active: bool = True) -> None: ...

    @property
    def innovation(self) -> tuple[float, float | None] | None: ...
