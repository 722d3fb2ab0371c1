"""Formation control laws and input limits. Pure mathematics: no I/O."""

from swarm.control.iol import IOL
from swarm.control.linearized import Linearized
from swarm.control.ll import LL
from swarm.control.lqr import LQR
from swarm.control.saturation import saturate
from swarm.model.pair import Relative, Target

__all__ = ["IOL", "LL", "LQR", "Linearized", "Relative", "Target", "saturate"]
