"""Kinematics, relative geometry and leader profiles. Pure mathematics: no I/O."""

from swarm.model.angles import wrap, wrap_array
from swarm.model.geometry import l_phi, l_phi_rates, place_follower, theta12
from swarm.model.unicycle import Pose, step, velocity

__all__ = [
    "Pose",
    "l_phi",
    "l_phi_rates",
    "place_follower",
    "step",
    "theta12",
    "velocity",
    "wrap",
    "wrap_array",
]
