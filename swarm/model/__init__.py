"""Kinematics, relative geometry and leader profiles. Pure mathematics: no I/O.

Import from the modules (:mod:`~swarm.model.unicycle`, :mod:`~swarm.model.geometry`, ...):
the package re-exports nothing.
"""
