"""What a batch of runs shares and what each run of it has of its own.

A batch is many runs of one formation: the same robots, follow graph, laws, observers,
saturation modes, leader profiles, control rate, duration, offset ``d`` and phase step (its
:func:`structure`); every *number* else (seed, gains, weights, targets, initial poses, noise,
limits, latency, jitter, loss) may differ from run to run and becomes an array over runs
(:func:`column`). Configs of different structures go into different batches
(:func:`group`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import msgspec
import numpy as np

from swarm import config as cfg
from swarm.agent.follower import Limits, LLFollower, LPhiFollower
from swarm.control.iol import IOL
from swarm.control.linearized import Linearized
from swarm.control.ll import LL
from swarm.control.lqr import LQR
from swarm.estimation.ekf_batch import BatchEKF
from swarm.estimation.luenberger import Luenberger
from swarm.model.formation import Relation
from swarm.model.pair import Target
from swarm.model.xp import ARRAY
from swarm.sim.streams import NormalStreams

__all__ = [
    "structure",
    "group",
    "of",
    "column",
    "controller",
    "limits",
    "link",
    "noise_std",
    "law",
    "ll_law",
    "estimator",
    "relation",
    "brain",
    "brain_kind",
]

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


Columns = Sequence[tuple[cfg.Config, str]]
"""What one stacked array is over: ``(run's config, robot id)`` per column. A batch's robot is
one run per column (:func:`of`); the batch simulator stacks followers of one brain structure
(their ``(robot, run)`` pairs) into one array, so that one array operation serves them all."""


def of(configs: Sequence[cfg.Config], rid: str) -> list[tuple[cfg.Config, str]]:
    """Robot ``rid`` in every run of ``configs``, one column per run."""
    return [(c, rid) for c in configs]


def column(cols: Columns, get: Callable[[cfg.Robot], float]) -> np.ndarray:
    """``get(robot)`` of each column's robot, as a float array over the columns."""
    return np.array([float(get(c.robot(rid))) for c, rid in cols])


def controller(robot: cfg.Robot) -> cfg.Controller:
    return robot.controller or cfg.DEFAULT_CONTROLLER


def limits(robot: cfg.Robot) -> cfg.Limits:
    return robot.limits or cfg.DEFAULT_LIMITS


def link(robot: cfg.Robot) -> cfg.Link:
    return robot.link or cfg.DEFAULT_LINK


def noise_std(robot: cfg.Robot) -> float:
    return math.sqrt((robot.sensor or cfg.DEFAULT_SENSOR).range_noise_var)


def _first(cols: Columns) -> tuple[cfg.Config, cfg.Robot]:
    c, rid = cols[0]
    return c, c.robot(rid)


def law(cols: Columns):
    """The l-phi law over the columns (:mod:`swarm.control`, ``xp = numpy``)."""
    c, r0 = _first(cols)
    c0, d, dt = controller(r0), c.d, c.dt

    def col(get):
        return column(cols, lambda r: get(controller(r)))

    if isinstance(c0, cfg.IOL):
        return IOL(col(lambda c: c.k[0]), col(lambda c: c.k[1]), d, ARRAY)
    if isinstance(c0, cfg.Linearized):
        return Linearized(col(lambda c: c.a), d, ARRAY)
    if isinstance(c0, cfg.LQR):
        return LQR((col(lambda c: c.q[0]), col(lambda c: c.q[1])),
                   (col(lambda c: c.r[0]), col(lambda c: c.r[1])), d,
                   dt if c0.discrete else None, ARRAY)
    raise TypeError(f"unknown controller {c0!r}")


def ll_law(cols: Columns) -> LL:
    """The l-l law over the columns."""
    def col(i):
        return column(cols, lambda r: controller(r).k[i])

    return LL(col(0), col(1), cols[0][0].d, xp=ARRAY)


def estimator(cols: Columns, target: Target):
    """The bearing estimator over the columns, or ``None``."""
    c, r0 = _first(cols)
    o0, d, dt = r0.observer, c.d, c.dt
    if o0 is None or isinstance(o0, cfg.NoObserver):
        return None

    def col(get):
        return column(cols, lambda r: get(r.observer))

    if isinstance(o0, cfg.Luenberger):
        return Luenberger(col(lambda o: o.h1), target, d, dt, ARRAY)
    if isinstance(o0, cfg.EKF):
        var = column(cols, lambda r: (r.sensor or cfg.DEFAULT_SENSOR).range_noise_var)
        return BatchEKF((col(lambda o: o.q[0]), col(lambda o: o.q[1])),
                        (col(lambda o: o.p0[0]), col(lambda o: o.p0[1])), var, target.phi,
                        d, dt, ARRAY)
    raise TypeError(f"unknown observer {o0!r}")


def relation(cols: Columns) -> Relation:
    """The followers' :class:`~swarm.model.formation.Relation`, its targets over the columns
    (its leaders those of the first column's robot)."""
    _, r0 = _first(cols)
    if isinstance(r0.follow, cfg.LPhi):
        target = (column(cols, lambda r: r.follow.l), column(cols, lambda r: r.follow.phi))
    else:
        target = (column(cols, lambda r: r.follow.l[0]), column(cols, lambda r: r.follow.l[1]))
    return Relation(r0.relation.scheme, r0.relation.leaders, target)


def brain(cols: Columns) -> LPhiFollower | LLFollower:
    """The followers' brain over the columns: what :func:`swarm.agent.brain.build_follower`
    builds for one robot, with arrays over columns and each column's own noise stream (the
    one its robot draws from in a run alone). The columns share a :func:`brain_kind`."""
    c0, robot = _first(cols)
    index = {r.id: i for i, r in enumerate(c0.robots)}  # the robot list is structure
    noise = NormalStreams([[c.seed, index[rid]] for c, rid in cols])
    std = column(cols, noise_std)
    lim = Limits(column(cols, lambda r: limits(r).v_max),
                 column(cols, lambda r: limits(r).omega_max), limits(robot).saturation)
    rel = relation(cols)
    if rel.scheme == "l-phi":
        target = Target(*rel.target)
        return LPhiFollower(law(cols), target, estimator(cols, target), std, lim, xp=ARRAY,
                            noise=noise)
    return LLFollower(ll_law(cols), rel.target, std, lim, xp=ARRAY, noise=noise)


def brain_kind(robot: cfg.Robot) -> tuple:
    """What followers must share to run as one stacked brain: scheme, law, observer kind and
    saturation mode (their numbers may differ)."""
    c, o = controller(robot), robot.observer
    return (robot.relation.scheme, type(c).__name__, getattr(c, "discrete", None),
            type(o).__name__, limits(robot).saturation)
