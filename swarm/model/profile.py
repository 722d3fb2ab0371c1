"""Leader velocity profiles: ``v(t)`` and ``omega(t, v)`` given as safe expressions."""

from __future__ import annotations

import math

import numpy as np

from swarm.model.expr import Expr, ExprError, compile_expr

__all__ = ["LeaderProfile", "Tabulated"]

V_NAMES = frozenset({"t"})
OMEGA_NAMES = frozenset({"t", "v"})


class LeaderProfile:
    """A leader's input profile, compiled once at construction.

    Parameters
    ----------
    v : str
        Linear speed of the reference point, m/s, an expression of ``t`` (s).
    omega : str
        Angular rate, rad/s, an expression of ``t`` (s) and ``v`` (m/s, the value of ``v`` at
        the same instant). Default ``"0"``.

    Raises
    ------
    ExprError
        If either text is not an allowed expression; ``err.key`` is ``"v"`` or ``"omega"``.
        Evaluation raises it too (same ``key``) when a result is not finite.
    """

    __slots__ = ("omega_expr", "v_expr")

    def __init__(self, v: str, omega: str = "0") -> None:
        self.v_expr: Expr = _compile(v, V_NAMES, "v")
        self.omega_expr: Expr = _compile(omega, OMEGA_NAMES, "omega")

    @property
    def v_text(self) -> str:
        """Source text of ``v``."""
        return self.v_expr.text

    @property
    def omega_text(self) -> str:
        """Source text of ``omega``."""
        return self.omega_expr.text

    def __call__(self, t: float) -> tuple[float, float]:
        """Inputs at time ``t`` (s): ``(v`` m/s, ``omega`` rad/s) as Python floats."""
        t = float(t)
        v = _finite(self.v_expr(t=t), self.v_expr, "v", t)
        omega = _finite(self.omega_expr(t=t, v=v), self.omega_expr, "omega", t)
        return float(v), float(omega)

    def arrays(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inputs over an array of times ``t`` (s): arrays ``(v`` m/s, ``omega`` rad/s) of
        ``t``'s shape."""
        t = np.asarray(t, dtype=float)
        v = np.broadcast_to(np.asarray(self.v_expr(t=t), dtype=float), t.shape).copy()
        v = _finite(v, self.v_expr, "v", t)
        omega = np.asarray(self.omega_expr(t=t, v=v), dtype=float)
        omega = _finite(np.broadcast_to(omega, t.shape).copy(), self.omega_expr, "omega", t)
        return v, omega

    def __repr__(self) -> str:
        return f"LeaderProfile(v={self.v_text!r}, omega={self.omega_text!r})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LeaderProfile):
            return NotImplemented
        return (self.v_text, self.omega_text) == (other.v_text, other.omega_text)

    def __hash__(self) -> int:
        return hash((self.v_text, self.omega_text))


class Tabulated:
    """A profile evaluated ahead at the instants a simulation will ask for, looked up there.

    A simulated leader asks for its inputs at its tick times, known before the run; one
    evaluation over all of them (:meth:`LeaderProfile.arrays`, the values the batch simulator
    uses too) replaces an expression evaluation per tick. Any other instant, or every instant
    of a profile that fails somewhere, is evaluated as it comes.
    """

    __slots__ = ("profile", "table")

    def __init__(self, profile: LeaderProfile, times: list[float]) -> None:
        self.profile = profile
        try:
            v, omega = profile.arrays(np.array(times))
            self.table = dict(zip(times, zip(v.tolist(), omega.tolist(), strict=True),
                                  strict=True))
        except ExprError:
            self.table = {}

    def __call__(self, t: float) -> tuple[float, float]:
        """Inputs at time ``t`` (s), as :meth:`LeaderProfile.__call__`."""
        u = self.table.get(t)
        return u if u is not None else self.profile(t)


def _compile(text: str, names: frozenset[str], key: str) -> Expr:
    try:
        return compile_expr(text, names)
    except ExprError as exc:
        raise ExprError(str(exc), key=key) from None


def _finite(value, expr: Expr, key: str, t):
    if isinstance(value, float) and math.isfinite(value):  # a leader's every tick: no numpy
        return value
    ok = np.isfinite(value)
    if np.all(ok):
        return value
    if np.ndim(value) == 0:
        bad_t, bad = float(t), float(value)
    else:
        i = int(np.flatnonzero(~np.ravel(ok))[0])
        bad_t, bad = float(np.ravel(t)[i]), float(np.ravel(value)[i])
    raise ExprError(f"{key} = {expr.text!r} is not finite at t = {bad_t:g} s (got {bad})", key=key)
