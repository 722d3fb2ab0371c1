"""Input limits for a differential-drive robot."""

from __future__ import annotations

import math


def saturate(
    v: float, w: float, v_max: float, w_max: float, mode: str = "curvature"
) -> tuple[float, float, bool]:
    """Bound ``|v| <= v_max`` (m/s) and ``|w| <= w_max`` (rad/s).

    Parameters
    ----------
    v, w : float
        Commanded linear and angular velocity.
    v_max, w_max : float
        Limits (``inf`` for none).
    mode : {"curvature", "clip"}
        ``"curvature"`` scales both inputs by one factor so the commanded curvature ``w / v`` (and
        so the path the axle takes) is kept; ``"clip"`` clips each input on its own.

    Returns
    -------
    v, w, saturated : float, float, bool
        Bounded inputs and whether any limit was active. Non-finite commands give ``(0, 0, True)``:
        a robot must never be handed NaN.
    """
    if not (math.isfinite(v) and math.isfinite(w)):
        return 0.0, 0.0, True
    if mode == "clip":
        vs = max(-v_max, min(v_max, v))
        ws = max(-w_max, min(w_max, w))
        return vs, ws, (vs != v or ws != w)
    scale = 1.0
    if abs(v) > v_max:
        scale = v_max / abs(v)
    if abs(w) > w_max:
        scale = min(scale, w_max / abs(w))
    if scale < 1.0:
        return v * scale, w * scale, True
    return v, w, False
