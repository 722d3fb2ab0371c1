"""How each estimator degrades when the robots' bodies are not the model it assumes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from swarm import config as cfg
from swarm.rundata import outcome
from swarm.sim import sweep
from swarm.study.runner import run_together

MISMATCH = {  # case -> {robot: Plant}
    "none": {},
    "follower actuator noise 0.05 m/s, 0.2 rad/s": {"r2": cfg.Plant(noise=(0.05, 0.2))},
    "follower actuator noise 0.1 m/s, 0.5 rad/s": {"r2": cfg.Plant(noise=(0.1, 0.5))},
    "follower wheel slip, 10 % short": {"r2": cfg.Plant(scale=(0.9, 0.9))},
    "follower wheel slip, 20 % short": {"r2": cfg.Plant(scale=(0.8, 0.8))},
    "leader speed noise 0.1 m/s": {"r1": cfg.Plant(noise=(0.1, 0.0))},
    "leader speed noise 0.3 m/s": {"r1": cfg.Plant(noise=(0.3, 0.0))},
}

Cell = tuple[float, float, float]  # kept fraction, median tail RMS (m), median est. RMS (rad)


def mismatch(base: cfg.Config, estimators: dict[str, cfg.Observer], n_seeds: int,
             run: Callable[[list, str], list],
             cases: dict[str, dict[str, cfg.Plant]] = MISMATCH) -> dict[tuple[str, str], Cell]:
    """``(estimator label, case) -> (kept fraction, median tail RMS of l - l_d in m, median
    bearing-estimate tail RMS in rad, NaN without an estimate)`` over ``n_seeds`` seeds of
    ``base`` with each estimator on ``r2`` and each case's plants."""
    configs: dict[tuple[str, str], list[cfg.Config]] = {}
    for est_label, obs in estimators.items():
        for case, plants in cases.items():
            c = cfg.with_robot(base, "r2", observer=obs)
            for rid, plant in plants.items():
                c = cfg.with_robot(c, rid, plant=plant)
            configs[est_label, case] = sweep.seeds(c, n_seeds)
    results = run_together(run, configs, f"mismatch: {len(estimators)} estimators x "
                                         f"{len(cases)} plants")
    return {key: cell(docs) for key, docs in results.items()}


def cell(docs: list[dict]) -> Cell:
    """Kept fraction, median tail RMS of ``l - l_d`` (m) and median bearing-estimate tail
    RMS (rad; NaN when no run estimates) of the first link over ``docs``."""
    kept = sum(map(outcome.kept, docs)) / len(docs)
    rms = float(np.median([d["links"][0]["rms_tail"][0] for d in docs]))
    est = float(np.median([(d["links"][0]["est_rms_tail"] or [np.nan, np.nan])[1]
                           for d in docs]))
    return kept, rms, est
