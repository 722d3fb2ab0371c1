"""Formation control laws and input limits. Pure mathematics: no I/O."""

from swarm.control.iol import IOL
from swarm.control.linearized import Linearized
from swarm.control.ll import LL
from swarm.control.lqr import LQR
from swarm.control.relative import Relative, Target
from swarm.control.saturation import saturate

__all__ = ["IOL", "LL", "LQR", "Linearized", "Relative", "Target", "saturate"]
