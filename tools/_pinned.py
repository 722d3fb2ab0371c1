"""The pinned floating-point environment of the studies (:mod:`swarm.study.pinned`), for the
scripts here: ``pin()`` before numpy is imported re-executes the script with it."""

from swarm.study.pinned import PINNED, pin

__all__ = ["PINNED", "pin"]
