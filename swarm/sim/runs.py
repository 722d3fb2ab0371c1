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
from swarm.sim.streams import NormalStreams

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


def column(configs: Sequence[cfg.Config], rid: str, get: Callable[[cfg.Robot], float]
           ) -> np.ndarray:
    """``get(robot)`` of robot ``rid`` in every run, as a float array over runs."""
    return np.array([float(get(c.robot(rid))) for c in configs])


def controller(robot: cfg.Robot) -> cfg.Controller:
    return robot.controller or cfg.DEFAULT_CONTROLLER


def limits(robot: cfg.Robot) -> cfg.Limits:
    return robot.limits or cfg.DEFAULT_LIMITS


def link(robot: cfg.Robot) -> cfg.Link:
    return robot.link or cfg.DEFAULT_LINK


def noise_std(robot: cfg.Robot) -> float:
    return math.sqrt((robot.sensor or cfg.DEFAULT_SENSOR).range_noise_var)


def law(configs: Sequence[cfg.Config], rid: str):
    """The l-phi law of follower ``rid`` over runs (:mod:`swarm.control`, ``xp = numpy``)."""
    c0, d, dt = controller(configs[0].robot(rid)), configs[0].d, configs[0].dt

    def col(get):
        return column(configs, rid, lambda r: get(controller(r)))

    if isinstance(c0, cfg.IOL):
        return IOL(col(lambda c: c.k[0]), col(lambda c: c.k[1]), d, np)
    if isinstance(c0, cfg.Linearized):
        return Linearized(col(lambda c: c.a), d, np)
    if isinstance(c0, cfg.LQR):
        return LQR((col(lambda c: c.q[0]), col(lambda c: c.q[1])),
                   (col(lambda c: c.r[0]), col(lambda c: c.r[1])), d,
                   dt if c0.discrete else None, np)
    raise TypeError(f"unknown controller {c0!r}")


def ll_law(configs: Sequence[cfg.Config], rid: str) -> LL:
    """The l-l law of follower ``rid`` over runs."""
    def col(i):
        return column(configs, rid, lambda r: controller(r).k[i])

    return LL(col(0), col(1), configs[0].d, xp=np)


def estimator(configs: Sequence[cfg.Config], rid: str, target: Target):
    """The bearing estimator of follower ``rid`` over runs, or ``None``."""
    o0, d, dt = configs[0].robot(rid).observer, configs[0].d, configs[0].dt
    if o0 is None or isinstance(o0, cfg.NoObserver):
        return None

    def col(get):
        return column(configs, rid, lambda r: get(r.observer))

    if isinstance(o0, cfg.Luenberger):
        return Luenberger(col(lambda o: o.h1), target, d, dt, np)
    if isinstance(o0, cfg.EKF):
        var = column(configs, rid, lambda r: (r.sensor or cfg.DEFAULT_SENSOR).range_noise_var)
        return BatchEKF((col(lambda o: o.q[0]), col(lambda o: o.q[1])),
                        (col(lambda o: o.p0[0]), col(lambda o: o.p0[1])), var, target.phi,
                        d, dt, np)
    raise TypeError(f"unknown observer {o0!r}")


def relation(configs: Sequence[cfg.Config], rid: str) -> Relation:
    """Follower ``rid``'s :class:`~swarm.model.formation.Relation`, its targets over runs."""
    r0 = configs[0].robot(rid)
    follow = r0.follow
    if isinstance(follow, cfg.LPhi):
        target = (column(configs, rid, lambda r: r.follow.l),
                  column(configs, rid, lambda r: r.follow.phi))
    else:
        target = (column(configs, rid, lambda r: r.follow.l[0]),
                  column(configs, rid, lambda r: r.follow.l[1]))
    return Relation(r0.relation.scheme, r0.relation.leaders, target)


def brain(configs: Sequence[cfg.Config], rid: str) -> LPhiFollower | LLFollower:
    """Follower ``rid``'s brain over runs: what :func:`swarm.agent.brain.build_follower` builds
    for one robot, with arrays over runs and one noise stream per run."""
    c0 = configs[0]
    robot = c0.robot(rid)
    index = [r.id for r in c0.robots].index(rid)
    noise = NormalStreams([[c.seed, index] for c in configs])
    std = column(configs, rid, noise_std)
    lim = Limits(column(configs, rid, lambda r: limits(r).v_max),
                 column(configs, rid, lambda r: limits(r).omega_max), limits(robot).saturation)
    rel = relation(configs, rid)
    if rel.scheme == "l-phi":
        target = Target(*rel.target)
        return LPhiFollower(law(configs, rid), target, estimator(configs, rid, target), std, lim,
                            xp=np, noise=noise)
    return LLFollower(ll_law(configs, rid), rel.target, std, lim, xp=np, noise=noise)
