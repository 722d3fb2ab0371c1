"""What a batch of runs shares and what each run of it has of its own.

A batch is many runs of one formation: the same robots, follow graph, laws, observers,
saturation modes, leader profiles, control rate, duration, offset ``d`` and phase step (its
:func:`structure`); every *number* else (seed, gains, weights, targets, initial poses, noise,
limits, latency, jitter, loss) may differ from run to run and becomes an array over runs
(:func:`column`). Configs of different structures go into different batches
(:func:`group`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import msgspec
import numpy as np

from swarm import config as cfg
from swarm.agent import brain as brain_mod
from swarm.agent.brain import Columns, brain_kind, controller, limits, link
from swarm.agent.follower import LLFollower, LPhiFollower
from swarm.model.formation import Relation
from swarm.model.xp import ARRAY
from swarm.sim.streams import NormalStreams

__all__ = ["Columns", "brain", "brain_kind", "column", "controller", "group", "limits", "link",
           "of", "relation", "structure"]

# Numbers that fix a batch's time grid: they are structure, not per-run parameters.
_STRUCTURAL_NUMBERS = frozenset({"duration", "rate", "d", "phase_step"})


def structure(config: cfg.Config) -> str:
    """The part of ``config`` every run of one batch shares, as a string key: the config
    with every per-run number left out (see the module docstring)."""

    def strip(x: Any, top: bool = False) -> Any:
        if isinstance(x, dict):
            return {k: v if top and k in _STRUCTURAL_NUMBERS else strip(v)
                    for k, v in x.items() if not (top and k in ("seed", "name", "description"))}
        if isinstance(x, (list, tuple)):
            return [strip(v) for v in x]
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            return x
        return None

    return msgspec.json.encode(strip(msgspec.to_builtins(config), top=True)).decode()


def group(configs: Sequence[cfg.Config]) -> list[list[int]]:
    """Indices of ``configs`` by structure, each group in input order, groups in order of
    their first member."""
    groups: dict[str, list[int]] = {}
    for i, c in enumerate(configs):
        groups.setdefault(structure(c), []).append(i)
    return list(groups.values())


def of(configs: Sequence[cfg.Config], rid: str) -> list[tuple[cfg.Config, str]]:
    """Robot ``rid`` in every run of ``configs``, one column per run
    (:data:`swarm.agent.brain.Columns`)."""
    return [(c, rid) for c in configs]


def column(cols: Columns, get: Callable[[cfg.Robot], float]) -> np.ndarray:
    """``get(robot)`` of each column's robot, as a float array over the columns."""
    return brain_mod.column(cols, get, ARRAY)


def relation(cols: Columns) -> Relation:
    """The followers' :class:`~swarm.model.formation.Relation`, its targets over the columns
    (its leaders those of the first column's robot)."""
    c, rid = cols[0]
    r0 = c.robot(rid)
    return Relation(r0.relation.scheme, r0.relation.leaders, brain_mod.targets(cols, ARRAY))


def brain(cols: Columns) -> LPhiFollower | LLFollower:
    """The followers' brain over the columns (:func:`swarm.agent.brain.brain` on arrays),
    each column with its own noise stream: the one its robot draws from in a run alone. The
    columns share a :func:`~swarm.agent.brain.brain_kind`."""
    c0 = cols[0][0]
    index = {r.id: i for i, r in enumerate(c0.robots)}  # the robot list is structure
    noise = NormalStreams([[c.seed, index[rid]] for c, rid in cols])
    return brain_mod.brain(cols, ARRAY, noise)
