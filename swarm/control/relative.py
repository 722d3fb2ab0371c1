"""What an ``l-phi`` follower knows about its pair at one control tick."""

from __future__ import annotations

from typing import NamedTuple


class Relative(NamedTuple):
    """The ``l-phi`` state of a leader-follower pair and the leader's inputs.

    Attributes
    ----------
    l : float
        Distance between the offset points, m (measured or estimated).
    phi : float
        Bearing of the follower from the leader's heading, rad (measured or estimated).
    theta12 : float
        ``wrap(theta1 - theta2)``, rad.
    v1, w1 : float
        Leader's linear (m/s) and angular (rad/s) velocity.
    """

    l: float
    phi: float
    theta12: float
    v1: float
    w1: float


class Target(NamedTuple):
    """Desired ``l-phi`` formation: distance ``l`` (m) and bearing ``phi`` (rad)."""

    l: float
    phi: float
