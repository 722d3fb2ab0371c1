"""Angle helpers. All angles are in radians."""

from __future__ import annotations

import math

from swarm.model.xp import SCALAR, Namespace

__all__ = ["TWO_PI", "wrap"]

TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI


def wrap(angle, xp: Namespace = SCALAR):
    """Wrap an angle to the interval (-pi, pi] (to rounding at -pi).

    ``angle + 2 pi floor((pi - angle) / (2 pi))``: there is no branch, which on arrays costs
    less than testing which elements need wrapping (numpy's ``fmod`` alone costs more than the
    whole formula). An angle already in the interval comes back exactly, but for two cases on
    arrays: ``-0.0`` becomes ``0.0``, and an angle within about 4e-16 above ``-pi`` comes back
    as ``pi`` plus an ulp (``pi - angle`` rounds to ``2 pi``). Floats skip the arithmetic for
    an angle in the interval.

    Parameters
    ----------
    angle : float or numpy.ndarray
        Angle in radians, any magnitude.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for a float, :mod:`numpy` for an array.

    Returns
    -------
    float or numpy.ndarray
        The equivalent angle in (-pi, pi]; NaN for a value that is not finite.
    """
    if xp is SCALAR and -math.pi < angle <= math.pi:  # a robot's tick: no arithmetic
        return angle
    return angle + TWO_PI * xp.floor((math.pi - angle) * INV_TWO_PI)
