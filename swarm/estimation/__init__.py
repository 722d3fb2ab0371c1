"""Estimators of the ``l-phi`` state from range, and prediction of delayed leader data.

Pure mathematics: no I/O.
"""

from swarm.estimation.base import BearingEstimator
from swarm.estimation.ekf import EKF
from swarm.estimation.luenberger import Luenberger
from swarm.estimation.prediction import predict_pose

__all__ = ["EKF", "BearingEstimator", "Luenberger", "predict_pose"]
