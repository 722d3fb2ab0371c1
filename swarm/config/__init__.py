"""Formation configs (:mod:`swarm.config.schema`); a package from here on."""

from swarm.config.schema import *  # noqa: F403
from swarm.config.schema import __all__, dumps  # noqa: F401
