"""Estimators of the ``l-phi`` state from range, and prediction of delayed leader data.

Pure mathematics: no I/O. One estimator a module (:mod:`~swarm.estimation.luenberger`,
:mod:`~swarm.estimation.ekf`, :mod:`~swarm.estimation.ekf_batch`), their interface
(:mod:`~swarm.estimation.base`), the shared motion model (:mod:`~swarm.estimation.pairmotion`)
and :mod:`~swarm.estimation.prediction`; import from them: the package re-exports nothing,
so that importing it does not load filterpy (whose ``scipy.stats`` costs about two seconds
at process start-up).
"""
