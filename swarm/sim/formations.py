"""Formation configs made in code: the chained strip of triangles of ``configs/chain5.toml``.

Robot ``r1`` leads; ``r2`` keeps ``l-phi`` to ``r1``; every later ``r{i}`` keeps ``l-l`` to
the two robots before it. The slots are equilateral triangles of side ``side`` (m) trailing
the leader, alternately on its left row (odd ids) and right row (even ids).
"""

from __future__ import annotations

import math
from typing import Any

from swarm import config as cfg

__all__ = ["strip_slots", "triangle_strip"]


def strip_slots(n: int, side: float) -> list[tuple[float, float]]:
    """Slot positions (m) in the leader's frame (leader at the origin heading +x)."""
    h = side * math.sqrt(3.0) / 2.0
    return [(-i * side / 2.0, 0.0 if i % 2 == 0 else -h) for i in range(n)]


def triangle_strip(
    n: int, side: float = 1.5, rate: float = 100.0, duration: float = 60.0, seed: int = 0,
    v: str = "0.8", omega: str = "0.2*sin(0.25*t)", offset: float = 0.3,
    name: str | None = None,
) -> cfg.Config:
    """A validated ``n``-robot chain (``n >= 3``), followers started ``offset`` m off their slots.

    The offsets alternate in direction but keep every ``l-l`` follower on the same side of its
    two leaders as its slot, so each converges to its own slot and not to the mirror one.
    Followers run IOL with ``k = (1.5, 1.5)`` and inputs bounded to 2 m/s and 3 rad/s.
    """
    if n < 3:
        raise ValueError("a triangle strip needs at least 3 robots")
    robots: list[dict[str, Any]] = []
    for i, (x, y) in enumerate(strip_slots(n, side)):
        robot: dict[str, Any] = {"id": f"r{i + 1}"}
        if i == 0:
            robot |= {"pose": [0.0, 0.0, 0.0], "leader": {"v": str(v), "omega": str(omega)}}
        else:
            s = 1.0 if i % 2 else -1.0
            robot["pose"] = [x - offset, y + s * -offset * 0.5, s * 0.1]
            robot["follow"] = (
                {"scheme": "l-phi", "leader": "r1", "l": side, "phi": -2.0 * math.pi / 3.0}
                if i == 1
                else {"scheme": "l-l", "leaders": [f"r{i - 1}", f"r{i}"], "l": [side, side]}
            )
            robot["controller"] = {"kind": "iol", "k": [1.5, 1.5]}
            robot["limits"] = {"v_max": 2.0, "omega_max": 3.0}
        robots.append(robot)
    data = {
        "name": name or f"chain{n}",
        "description": f"Triangle strip of {n} robots: one l-phi link, then l-l links",
        "duration": duration, "rate": rate, "d": 0.1, "seed": seed, "robots": robots,
    }
    return cfg.from_builtins(data, f"<triangle_strip({n})>")
