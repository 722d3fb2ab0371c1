"""Array namespaces: one kernel for Python floats and for arrays over runs.

Every kernel of :mod:`swarm.model`, :mod:`swarm.control` and :mod:`swarm.estimation` takes
its arithmetic from a namespace ``xp`` with numpy's names: :data:`SCALAR` (Python floats and
:mod:`math`) in robot processes, where numpy's per-call overhead would dominate a tick, and
:mod:`numpy` itself in the batch simulator, where every quantity is an array over runs. So a
law or an observer is written once and reads the same on one robot as on a thousand runs.

Branches are written as ``xp.where(condition, a, b)``: with floats it is ``a if condition
else b`` with both sides already evaluated, so a side that is not taken must still be safe to
compute (no division by a zero the condition excludes: guard the divisor, not the quotient).
Booleans combine with ``xp.logical_and`` / ``logical_or`` / ``logical_not`` (``~`` on a
Python bool is an integer).

Basic arithmetic (``+ - * /``, ``sqrt``, ``fmod``, ``floor``) is correctly rounded in both, so
a kernel gives the same bits on floats and on arrays; ``cos``, ``sin``, ``atan2``, ``hypot`` may
differ in the last place between :mod:`math` and numpy.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import TYPE_CHECKING, Any

__all__ = ["ARRAY", "SCALAR", "Namespace", "namespace_of"]


def _where(condition: Any, a: Any, b: Any) -> Any:
    return a if condition else b


def _maximum(a: Any, b: Any) -> Any:
    return b if b > a else a


def _minimum(a: Any, b: Any) -> Any:
    return b if b < a else a


def _and(a: Any, b: Any) -> bool:
    return bool(a and b)


def _or(a: Any, b: Any) -> bool:
    return bool(a or b)


def _not(a: Any) -> bool:
    return not a


def _floor(a: float) -> float:
    return float(math.floor(a)) if math.isfinite(a) else a


class _Scalar:
    """numpy's names over Python floats (see the module docstring).

    The functions sit in the instance's own dict: a robot's tick looks dozens of them up,
    and an instance attribute is found faster than a class's static method.
    """

    def __init__(self) -> None:
        self.__dict__.update(
            pi=math.pi, inf=math.inf, cos=math.cos, sin=math.sin, arctan2=math.atan2,
            hypot=math.hypot, sqrt=math.sqrt, fmod=math.fmod, floor=_floor, copysign=math.copysign,
            isfinite=math.isfinite, abs=abs, where=_where, maximum=_maximum, minimum=_minimum,
            logical_and=_and, logical_or=_or, logical_not=_not, any=bool, all=bool)

    if TYPE_CHECKING:
        # The names are set in __init__, out of the checker's sight: each is typed Any.
        def __getattr__(self, name: str) -> Any: ...

    def __repr__(self) -> str:
        return "SCALAR"


SCALAR = _Scalar()
"""The namespace of Python floats."""

class _Array:
    """numpy's names over arrays, with faster ``any``, ``all`` and ``hypot``.

    ``numpy.any`` spends about 1.4 us of Python around a 0.6 us reduction (800 booleans), and
    a batch step asks a few dozen times; ``logical_or.reduce(a, axis=None)`` is the same
    answer. ``numpy.hypot`` guards against overflow at 6.6 ns an element (800 of them), where
    ``sqrt(a a + b b)`` takes 3: the distances here are metres, and one that overflows is a
    diverged run either way. Every other name is numpy's own, looked up once.
    """

    def __init__(self) -> None:
        import numpy as np

        self._np = np
        lor, land = np.logical_or.reduce, np.logical_and.reduce
        sqrt = np.sqrt
        self.any = lambda a: lor(a, axis=None)
        self.all = lambda a: land(a, axis=None)
        self.hypot = lambda a, b: sqrt(a * a + b * b)

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._np, name)
        self.__dict__[name] = value
        return value

    def __repr__(self) -> str:
        return "ARRAY"


ARRAY = _Array()
"""numpy, for arrays over runs (the batch simulator)."""

Namespace = _Scalar | _Array | ModuleType
""":data:`SCALAR`, :data:`ARRAY` or :mod:`numpy` itself."""


def namespace_of(x: Any) -> Namespace:
    """:mod:`numpy` for an array, :data:`SCALAR` for anything else (a float, an int)."""
    import numpy as np

    return np if isinstance(x, np.ndarray) else SCALAR
