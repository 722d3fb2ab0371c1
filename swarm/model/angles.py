"""Angle helpers. All angles are in radians."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap(angle: float) -> float:
    """Wrap an angle to the interval (-pi, pi].

    Parameters
    ----------
    angle : float
        Angle in radians, any magnitude.

    Returns
    -------
    float
        The equivalent angle in (-pi, pi].
    """
    a = math.fmod(angle + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def wrap_array(angle: np.ndarray) -> np.ndarray:
    """Vectorised :func:`wrap`: every element mapped to (-pi, pi]."""
    a = np.mod(np.asarray(angle, dtype=float) + np.pi, TWO_PI)
    a = np.where(a <= 0.0, a + TWO_PI, a)
    return a - np.pi
