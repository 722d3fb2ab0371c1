"""What a formation config must satisfy beyond its schema: checks across robots and runs.

The schema (:mod:`swarm.config.schema`) has already checked each table on its own. Here: the
run can be kept (rate and length), robot ids are unique, every leader named is another robot
of the formation, the follow graph has no cycle, ``l-l`` followers only take what is defined
for them, leader profiles are valid and finite over the run, and no follower starts already
diverged. Each problem raises :class:`Invalid` with its key path; :func:`check` also fills in
the follower defaults.
"""

from __future__ import annotations

import msgspec
import numpy as np

from swarm.config.schema import FOLLOWER_DEFAULTS, IOL, LL, Config, LPhi, NoObserver, Robot
from swarm.model import formation
from swarm.model.expr import ExprError
from swarm.model.formation import divergence_bounds, true_errors
from swarm.model.unicycle import Pose

MAX_RATE = 10_000.0  # Hz: a control loop faster than this cannot be kept by a Python process
MAX_TICKS = 10_000_000  # duration x rate: about 28 h at 100 Hz, 1 GB and more of simulator logs


class Invalid(Exception):
    """A problem at ``key`` (a path such as ``robots[1].follow.leader``), before the config's
    source is known; :mod:`swarm.config` makes it a ``ConfigError``."""

    def __init__(self, key: str, what: str) -> None:
        super().__init__(f"{key}: {what}")
        self.key, self.what = key, what


def check(cfg: Config) -> Config:
    """``cfg`` checked, with every follower's missing settings tables filled in.

    Raises
    ------
    Invalid
        The first problem, with its key path (``robots[1].follow.leader``).
    """
    if cfg.rate > MAX_RATE:
        raise Invalid("rate", f"{cfg.rate:g} Hz is beyond {MAX_RATE:g} Hz, the fastest control "
                      "loop this system can keep")
    if cfg.duration * cfg.rate > MAX_TICKS:
        raise Invalid("duration", f"{cfg.duration:g} s at {cfg.rate:g} Hz is "
                      f"{cfg.duration * cfg.rate:.3g} ticks, more than {MAX_TICKS:.0e}; "
                      "shorten the run or lower the rate")
    first: dict[str, int] = {}
    for i, r in enumerate(cfg.robots):
        if r.id in first:
            raise Invalid(f"robots[{i}].id",
                          f"duplicate robot id {r.id!r} (first at robots[{first[r.id]}])")
        first[r.id] = i
    for i, r in enumerate(cfg.robots):
        _check_robot(cfg, r, f"robots[{i}]", first)
    _check_cycles(cfg, first)
    for i, r in enumerate(cfg.robots):
        if r.follow is not None:
            _check_start(cfg, r, f"robots[{i}]")
    filled = [
        r if r.leader else msgspec.structs.replace(r, **{
            key: default for key, default in FOLLOWER_DEFAULTS.items() if getattr(r, key) is None
        })
        for r in cfg.robots
    ]
    return msgspec.structs.replace(cfg, robots=filled)


def _check_robot(cfg: Config, r: Robot, at: str, ids: dict[str, int]) -> None:
    """A leader's profile over the run; the leaders a follower names and what l-l allows."""
    if r.leader is not None:
        try:
            r.leader.profile().arrays(_sample_times(cfg))
        except ExprError as exc:
            raise Invalid(f"{at}.leader.{exc.key or 'v'}", str(exc)) from None
        return
    f = r.follow
    keys = ["leader"] if isinstance(f, LPhi) else [f"leaders[{j}]" for j in range(2)]
    for key, lid in zip(keys, r.leader_ids, strict=True):
        if lid == r.id:
            raise Invalid(f"{at}.follow.{key}", f"robot {r.id!r} cannot follow itself")
        if lid not in ids:
            raise Invalid(f"{at}.follow.{key}",
                          f"unknown robot id {lid!r} (known: {', '.join(ids)})")
    if isinstance(f, LL):
        if r.controller is not None and not isinstance(r.controller, IOL):
            raise Invalid(f"{at}.controller.kind", f"{r.controller.__struct_config__.tag!r} is "
                          "not defined for l-l followers (only 'iol')")
        if r.observer is not None and not isinstance(r.observer, NoObserver):
            raise Invalid(f"{at}.observer.kind", "observers are for the unmeasured bearing of "
                          "l-phi; an l-l follower takes only 'none'")


def _check_start(cfg: Config, r: Robot, at: str) -> None:
    """A start that is not already divergence (:func:`swarm.model.formation.is_diverged`)."""
    rel = r.relation
    own = Pose(*r.pose)
    e = true_errors(rel, own, [Pose(*cfg.robot(lid).pose) for lid in rel.leaders])
    if not formation.is_diverged(rel, e):
        return
    # Only distance errors can diverge: the first for l-phi, either for l-l (one per leader).
    bounds = divergence_bounds(rel)
    i = next(i for i in range(2) if not abs(e[i]) <= bounds[i])
    lid, l_d = rel.leaders[i], rel.target[i]
    l0 = l_d + e[i]
    raise Invalid(f"{at}.pose", f"starts {l0:.3g} m from {lid!r}, {abs(e[i]):.3g} m "
                  f"off its target {l_d:g} m: beyond {formation.DIVERGENCE_FACTOR:g} x the "
                  "target, the run would count as diverged at t = 0; start it closer")


def _sample_times(cfg: Config) -> np.ndarray:
    """Control ticks over [0, duration] (at most 200001 samples), s."""
    n = cfg.duration * cfg.rate
    if n > 200_000:
        return np.linspace(0.0, cfg.duration, 200_001)
    return np.append(np.arange(int(n) + 1) / cfg.rate, cfg.duration)


def _check_cycles(cfg: Config, index: dict[str, int]) -> None:
    """No follow cycle; the one reported starts at its robot first in the file."""
    left = set(index) - set(cfg.topological_order())
    if not left:
        return
    rid, walk = min(left, key=index.__getitem__), []
    while rid not in walk:  # every robot left over has a leader left over: walk until a repeat
        walk.append(rid)
        rid = next(lid for lid in cfg.robots[index[rid]].leader_ids if lid in left)
    cyc = walk[walk.index(rid):]
    k = min(range(len(cyc)), key=lambda j: index[cyc[j]])
    cyc = cyc[k:] + cyc[:k]
    raise Invalid(f"robots[{index[cyc[0]]}].follow",
                  f"follow graph has a cycle: {' -> '.join(cyc + [cyc[0]])}")
