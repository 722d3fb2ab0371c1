"""A run tick by tick: each robot's poses and inputs, each follower link's errors.

What the simulators produce and what the analysis of a recording rebuilds, so the metrics
document (:mod:`swarm.rundata.metrics`) and the plots read a simulated and a recorded run the
same way. Rows are the common time grid ``t`` (s): control ticks ``k * dt`` of the run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LinkTrace", "Trace"]


@dataclass
class LinkTrace:
    """Per-tick record of one follower's formation link (true errors from true states)."""

    follower: str
    leaders: list[str]
    scheme: str
    errors: np.ndarray  # (K, 2): true errors, m and rad (l-phi) or m and m (l-l)
    est_errors: np.ndarray | None  # (K, 2): estimate minus truth of (l, phi), or None
    saturated: np.ndarray  # (K,) bool
    status: list[str] = field(default_factory=list)  # per tick: a Status (its leader not kept)
    age: np.ndarray | None = None  # (K,) s: its oldest leader sample's age at use (batch engine)
    loss: float | None = None  # fraction of its leaders' samples its links lost (batch engine)


@dataclass
class Trace:
    """A whole run, tick by tick."""

    name: str
    duration: float
    d: float
    t: np.ndarray  # (K,) s
    poses: dict[str, np.ndarray]  # id -> (K, 3)
    inputs: dict[str, np.ndarray]  # id -> (K, 2) applied (v, w)
    links: list[LinkTrace]
    targets: dict[str, tuple[float, float]]
    diverged: bool = False
