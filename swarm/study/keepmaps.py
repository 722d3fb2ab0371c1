"""Where the formation holds: the fraction of seeds that keep it over link latency x loss.

One map per controller and per leader prediction off and on; each cell is a sweep cell of
:mod:`swarm.sim.sweep` (``kept / runs``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from swarm import config as cfg
from swarm.sim import sweep
from swarm.sim.grid import Axis
from swarm.study.runner import run_together

LATENCIES = (0.0, 0.025, 0.05, 0.1, 0.15, 0.2)  # s, one way
LOSSES = (0.0, 0.1, 0.2, 0.3, 0.5)  # i.i.d. per sample

Maps = dict[tuple[str, bool], np.ndarray]  # (controller label, prediction) -> keep fraction


def keep_maps(base: cfg.Config, controllers: dict[str, cfg.Controller], n_seeds: int,
              run: Callable[[list, str], list], latencies: Sequence[float] = LATENCIES,
              losses: Sequence[float] = LOSSES) -> Maps:
    """Keep fraction of ``n_seeds`` seeds per latency (s, rows) x loss probability (columns)
    cell, for each of ``controllers`` on the follower ``r2`` of ``base``, prediction off and
    on; ``run(configs, label)`` makes the metrics documents."""
    axes = [Axis("robots.r2.link.latency", tuple(latencies)),
            Axis("robots.r2.link.loss", tuple(losses))]
    plans = {(label, predict): sweep.plan(cfg.with_robot(base, "r2", controller=ctrl,
                                                         link=cfg.Link(predict=predict)),
                                          axes, n_seeds)
             for label, ctrl in controllers.items() for predict in (False, True)}
    docs = run_together(run, {key: plan.configs() for key, plan in plans.items()},
                        f"keep maps: {len(controllers)} controllers, prediction off and on")
    maps: Maps = {}
    for key, plan in plans.items():
        cells = sweep.document(plan, docs[key])["cells"]
        kept = np.array([x["kept"] / x["runs"] for x in cells])
        maps[key] = kept.reshape(len(latencies), len(losses))
    return maps


def reach(values: Sequence[float], ok: Sequence[bool]) -> float | None:
    """The largest of ``values`` up to which every value is ``ok`` (``None`` if the first
    is not)."""
    last = None
    for value, good in zip(values, ok, strict=True):
        if not good:
            break
        last = value
    return last
