"""Formation configs made in code: the chained strip of triangles of ``configs/chain5.toml``.

Robot ``r1`` leads; ``r2`` keeps ``l-phi`` to ``r1``; every later ``r{i}`` keeps ``l-l`` to
the two robots before it. The slots are equilateral triangles of side ``side`` (m) trailing
the leader, alternately on its left row (odd ids) and right row (even ids).
"""

from __future__ import annotations

import math

from swarm import config as cfg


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
    """
    if n < 3:
        raise ValueError("a triangle strip needs at least 3 robots")
    slots = strip_slots(n, side)
    lines = [
        f'name = "{name or f"chain{n}"}"',
        f'description = "Triangle strip of {n} robots: one l-phi link, then l-l links"',
        f"duration = {duration!r}", f"rate = {rate!r}", "d = 0.1", f"seed = {seed}", "",
    ]
    for i, (x, y) in enumerate(slots):
        rid = f"r{i + 1}"
        if i == 0:
            pose = (0.0, 0.0, 0.0)
        else:
            s = 1.0 if i % 2 else -1.0
            pose = (x - offset, y + s * -offset * 0.5, s * 0.1)
        lines += ["[[robots]]", f'id = "{rid}"', f"pose = [{pose[0]!r}, {pose[1]!r}, {pose[2]!r}]"]
        if i == 0:
            lines += ["[robots.leader]", f'v = "{v}"', f'omega = "{omega}"']
        elif i == 1:
            lines += ["[robots.follow]", 'scheme = "l-phi"', 'leader = "r1"', f"l = {side!r}",
                      f"phi = {-2.0 * math.pi / 3.0!r}"]
        else:
            lines += ["[robots.follow]", 'scheme = "l-l"', f'leaders = ["r{i - 1}", "r{i}"]',
                      f"l = [{side!r}, {side!r}]"]
        if i > 0:
            lines += ["[robots.controller]", 'kind = "iol"', "k = [1.5, 1.5]",
                      "[robots.limits]", "v_max = 2.0", "omega_max = 3.0"]
        lines.append("")
    return cfg.parse_config("\n".join(lines), f"<triangle_strip({n})>")
