"""Angle helpers. All angles are in radians."""

from __future__ import annotations

import math

import numpy as np

from swarm.model.xp import SCALAR, Namespace

TWO_PI = 2.0 * math.pi


def wrap(angle, xp: Namespace = SCALAR):
    """Wrap an angle to the interval (-pi, pi].

    Parameters
    ----------
    angle : float or numpy.ndarray
        Angle in radians, any magnitude.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for a float, :mod:`numpy` for an array.

    Returns
    -------
    float or numpy.ndarray
        The equivalent angle in (-pi, pi].
    """
    inside = xp.logical_and(angle > -math.pi, angle <= math.pi)
    if xp.all(inside):  # the common case, returned exactly
        return angle
    a = xp.fmod(angle + math.pi, TWO_PI)
    a = xp.where(a <= 0.0, a + TWO_PI, a)
    return xp.where(inside, angle, a - math.pi)


def wrap_array(angle) -> np.ndarray:
    """:func:`wrap` of every element of an array (or anything numpy takes as one)."""
    return wrap(np.asarray(angle, dtype=float), np)
