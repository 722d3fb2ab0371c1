"""Input limits for a differential-drive robot."""

from __future__ import annotations

from swarm.model.xp import SCALAR, Namespace

__all__ = ["saturate", "brake"]


def saturate(v, w, v_max, w_max, mode: str = "curvature",
             xp: Namespace = SCALAR) -> tuple[float, float, bool]:
    """Bound ``|v| <= v_max`` (m/s) and ``|w| <= w_max`` (rad/s).

    Parameters
    ----------
    v, w : float or numpy.ndarray
        Commanded linear and angular velocity.
    v_max, w_max : float or numpy.ndarray
        Limits (``inf`` for none).
    mode : {"curvature", "clip"}
        ``"curvature"`` scales both inputs by one factor so the commanded curvature ``w / v`` (and
        so the path the axle takes) is kept; ``"clip"`` clips each input on its own.
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs.

    Returns
    -------
    v, w, saturated : float, float, bool
        Bounded inputs and whether any limit was active. Non-finite commands give ``(0, 0, True)``:
        a robot must never be handed NaN.
    """
    finite = xp.logical_and(xp.isfinite(v), xp.isfinite(w))
    within = xp.logical_and(xp.abs(v) <= v_max, xp.abs(w) <= w_max)
    if xp.all(xp.logical_and(finite, within)):  # the common case: nothing to bound
        return v, w, False
    if mode == "clip":
        vs = xp.maximum(-v_max, xp.minimum(v_max, v))
        ws = xp.maximum(-w_max, xp.minimum(w_max, w))
        sat = xp.logical_or(vs != v, ws != w)
    else:
        av, aw = xp.abs(v), xp.abs(w)
        over_v, over_w = av > v_max, aw > w_max
        # Each ratio is taken only where its limit is exceeded (so its divisor is not zero).
        scale = xp.where(over_v, v_max / xp.where(over_v, av, 1.0), 1.0)
        scale = xp.where(over_w, xp.minimum(scale, w_max / xp.where(over_w, aw, 1.0)), scale)
        sat = scale < 1.0
        vs, ws = xp.where(sat, v * scale, v), xp.where(sat, w * scale, w)
    return (xp.where(finite, vs, 0.0), xp.where(finite, ws, 0.0),
            xp.logical_or(sat, xp.logical_not(finite)))


def brake(v, w, decel, alpha, dt: float, xp: Namespace = SCALAR) -> tuple[float, float]:
    """Inputs one period ``dt`` (s) closer to standstill at the decelerations ``decel``
    (m/s^2) and ``alpha`` (rad/s^2): ``|v|`` and ``|w|`` shrink toward 0, signs kept. Inputs
    that are not finite numbers become 0 first."""
    finite = xp.logical_and(xp.isfinite(v), xp.isfinite(w))
    v, w = xp.where(finite, v, 0.0), xp.where(finite, w, 0.0)
    return (xp.copysign(xp.maximum(0.0, xp.abs(v) - decel * dt), v),
            xp.copysign(xp.maximum(0.0, xp.abs(w) - alpha * dt), w))
