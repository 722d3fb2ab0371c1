"""Formations built for lab scenarios from a shipped config."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import msgspec

from swarm import config as cfg


def twins(base: cfg.Config, follower: str, copies: int, name: str, duration: float,
          link: Mapping[str, Mapping[str, Any]] | None = None) -> cfg.Config:
    """``base``'s leader and ``copies`` identical copies of its ``follower``, ids ``r2``,
    ``r3``...: same start pose, relation, controller and limits, so that they differ only by
    the path their leader's data takes (``link[id]``, a ``[robots.link]`` table, e.g.
    ``{"r3": {"loss": 0.2}}``; the rest keep ``follower``'s).

    Robots do not collide in this system: copies sharing a slot run the same trajectory,
    and any difference between them is the network's.
    """
    data = msgspec.to_builtins(base)
    src = next(r for r in data["robots"] if r["id"] == follower)
    leader_id = base.leaders_of(follower)[0]
    if base.robot(leader_id).leader is None:
        raise ValueError(f"twins: {follower} must follow the leader directly")
    leader = next(r for r in data["robots"] if r["id"] == leader_id)
    leader = {**leader, "id": "r1"}
    follow = {**src["follow"], "leader": "r1"}
    robots = [leader]
    for i in range(copies):
        rid = f"r{i + 2}"
        robot = {**src, "id": rid, "follow": follow}
        if link and rid in link:
            robot["link"] = {**(src.get("link") or {}), **link[rid]}
        robots.append(robot)
    data.update(name=name, duration=duration, robots=robots,
                description=f"{copies} copies of {base.name}'s {follower}, one leader")
    return cfg.from_builtins(data, f"<twins of {base.name}'s {follower}>")
