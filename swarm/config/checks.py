"""Cross checks of a decoded formation config (what msgspec's types cannot say).

Each problem raises :class:`Bad` with the key path and what is wrong; :mod:`swarm.config`
turns it into the one-line ``ConfigError``. Also fills in the follower defaults.
"""

from __future__ import annotations

import math
import re
from typing import Any

import msgspec
import numpy as np

from swarm.config.schema import (
    _DEFAULTS,
    _FOLLOWER_KEYS,
    IOL,
    LL,
    Config,
    LPhi,
    NoObserver,
    Robot,
    _leaders,
)
from swarm.model.expr import ExprError


class Bad(Exception):
    def __init__(self, key: str, what: str) -> None:
        self.key, self.what = key, what


MAX_RATE = 10_000.0  # Hz: a control loop faster than this cannot be kept by a Python process
MAX_TICKS = 10_000_000  # duration x rate: about 28 h at 100 Hz, 1 GB and more of simulator logs
MIN_TARGET = 0.1  # m: twice the smallest range a follower acts on (control.follower.MIN_RANGE)
DIVERGENCE = 10.0  # a distance error beyond this many targets is divergence (sim.metrics)


def check(cfg: Config) -> Config:
    _check_finite(cfg, "")
    if cfg.rate > MAX_RATE:
        raise Bad("rate", f"{cfg.rate:g} Hz is beyond {MAX_RATE:g} Hz, the fastest control "
                  "loop this system can keep")
    if cfg.duration * cfg.rate > MAX_TICKS:
        raise Bad("duration", f"{cfg.duration:g} s at {cfg.rate:g} Hz is "
                  f"{cfg.duration * cfg.rate:.3g} ticks, more than {MAX_TICKS:.0e}; "
                  "shorten the run or lower the rate")
    first: dict[str, int] = {}
    for i, r in enumerate(cfg.robots):
        at = f"robots[{i}]"
        if r.id in first:
            raise Bad(f"{at}.id", f"duplicate robot id {r.id!r} (first at robots[{first[r.id]}])")
        first[r.id] = i
        if (r.leader is None) == (r.follow is None):
            has = "both [robots.leader] and" if r.leader else "neither [robots.leader] nor"
            raise Bad(at, f"has {has} [robots.follow]; exactly one is needed")
        for key in _FOLLOWER_KEYS:
            if r.leader is not None and getattr(r, key) is not None:
                raise Bad(f"{at}.{key}", f"{key} is a follower setting; a leader takes none")
    for i, r in enumerate(cfg.robots):
        _check_robot(cfg, r, f"robots[{i}]", first)
    _check_cycles(cfg, first)
    for i, r in enumerate(cfg.robots):
        if r.follow is not None:
            _check_start(cfg, r, f"robots[{i}]")
    filled = [
        r
        if r.leader
        else msgspec.structs.replace(
            r,
            **{k: _DEFAULTS[k] if getattr(r, k) is None else getattr(r, k) for k in _FOLLOWER_KEYS},
        )
        for r in cfg.robots
    ]
    return msgspec.structs.replace(cfg, robots=filled)


def _check_robot(cfg: Config, r: Robot, at: str, ids: dict[str, int]) -> None:
    if r.leader is not None:
        try:
            profile = r.leader.profile()
            profile.arrays(_sample_times(cfg))
        except ExprError as exc:
            raise Bad(f"{at}.leader.{exc.key or 'v'}", str(exc)) from None
        return
    f = r.follow
    keys = (
        [f"{at}.follow.leader"]
        if isinstance(f, LPhi)
        else [f"{at}.follow.leaders[{j}]" for j in range(2)]
    )
    for key, lid in zip(keys, _leaders(r), strict=True):
        if lid == r.id:
            raise Bad(key, f"robot {r.id!r} cannot follow itself")
        if lid not in ids:
            raise Bad(key, f"unknown robot id {lid!r} (known: {', '.join(ids)})")
    if isinstance(f, LL):
        if f.leaders[0] == f.leaders[1]:
            raise Bad(
                f"{at}.follow.leaders", f"the two leaders must differ, got {f.leaders[0]!r} twice"
            )
        if r.controller is not None and not isinstance(r.controller, IOL):
            raise Bad(
                f"{at}.controller.kind",
                f"{r.controller.__struct_config__.tag!r} is "
                "not defined for l-l followers (only 'iol')",
            )
        if r.observer is not None and not isinstance(r.observer, NoObserver):
            raise Bad(
                f"{at}.observer.kind",
                "observers are for the unmeasured bearing of "
                "l-phi; an l-l follower takes only 'none'",
            )
    if r.link is not None and r.link.burst is not None and r.link.loss != 0:
        raise Bad(f"{at}.link.loss", "set either loss or burst, not both")


def _check_start(cfg: Config, r: Robot, at: str) -> None:
    """Targets a follower can act on, and a start that is not already divergence."""
    f = r.follow
    targets = [f.l] if isinstance(f, LPhi) else list(f.l)
    key = f"{at}.follow.l"
    for j, (lid, l_d) in enumerate(zip(_leaders(r), targets, strict=True)):
        k = key if isinstance(f, LPhi) else f"{key}[{j}]"
        if l_d < MIN_TARGET:
            raise Bad(k, f"target distance {l_d:g} m is below {MIN_TARGET:g} m, closer than a "
                      "follower can measure and act on")
        leader = cfg.robot(lid).pose
        l0 = math.hypot(leader[0] - r.pose[0], leader[1] - r.pose[1])
        if abs(l0 - l_d) > DIVERGENCE * l_d:
            raise Bad(f"{at}.pose", f"starts {l0:.3g} m from {lid!r}, {abs(l0 - l_d):.3g} m off "
                      f"its target {l_d:g} m: beyond {DIVERGENCE:g} x the target, the run "
                      "would count as diverged at t = 0; start it closer")


def _sample_times(cfg: Config) -> np.ndarray:
    """Control ticks over [0, duration] (at most 200001 samples), s."""
    n = cfg.duration * cfg.rate
    if n > 200_000:
        return np.linspace(0.0, cfg.duration, 200_001)
    return np.append(np.arange(int(n) + 1) / cfg.rate, cfg.duration)


def _check_cycles(cfg: Config, index: dict[str, int]) -> None:
    left = set(index) - set(cfg.topological_order())
    if not left:
        return
    rid, walk = min(left, key=index.__getitem__), []
    while rid not in walk:  # every robot left over has a leader left over: walk until a repeat
        walk.append(rid)
        rid = next(lid for lid in _leaders(cfg.robots[index[rid]]) if lid in left)
    cyc = walk[walk.index(rid) :]
    k = min(range(len(cyc)), key=lambda j: index[cyc[j]])
    cyc = cyc[k:] + cyc[:k]
    raise Bad(
        f"robots[{index[cyc[0]]}].follow",
        f"follow graph has a cycle: {' -> '.join(cyc + [cyc[0]])}",
    )


def _check_finite(obj: Any, at: str) -> None:
    if isinstance(obj, msgspec.Struct):
        for name in obj.__struct_fields__:
            _check_finite(getattr(obj, name), f"{at}.{name}" if at else name)
    elif isinstance(obj, (list, tuple)):
        for j, item in enumerate(obj):
            _check_finite(item, f"{at}[{j}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        if math.isnan(obj) or not re.search(r"\.(v_max|omega_max)$", at):
            raise Bad(at, f"expected a finite number, got {obj}")


# ---- msgspec ValidationError -> "key path: what is wrong" ----------------------------------
