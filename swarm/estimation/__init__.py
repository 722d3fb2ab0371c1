"""Estimators of the ``l-phi`` state from range, and prediction of delayed leader data.

Pure mathematics: no I/O. :class:`EKF` is imported on first use: filterpy pulls in
``scipy.stats``, which costs about two seconds at process start-up.
"""

from typing import Any

from swarm.estimation.base import BearingEstimator
from swarm.estimation.luenberger import Luenberger
from swarm.estimation.prediction import predict_pose

__all__ = ["EKF", "BearingEstimator", "Luenberger", "predict_pose"]


def __getattr__(name: str) -> Any:
    if name == "EKF":
        from swarm.estimation.ekf import EKF

        return EKF
    raise AttributeError(name)
