"""The laws compared where their inputs are comparable: under the same input limit, and
along each law's gain at equal peak input ``|omega|``."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from swarm import config as cfg
from swarm.rundata.metrics import trace_document
from swarm.sim.engine import simulate

OMEGA_LIMITS = (5.0, 10.0, 20.0, 40.0, 80.0)  # rad/s

Curve = tuple[np.ndarray, np.ndarray]  # peak |omega| (rad/s), settle time (s, NaN: none)


class LikeForLike(NamedTuple):
    """What :func:`like_for_like` found.

    Attributes
    ----------
    limited : dict
        Label -> metrics documents, one per ``omega_max`` of :data:`OMEGA_LIMITS`.
    settle : dict
        Label -> settle time (s) under each limit, ``None`` if diverged or not settled.
    curves : dict
        Gain-sweep label -> :data:`Curve`, one point per swept gain.
    """

    limited: dict[str, list[dict]]
    settle: dict[str, list[float | None]]
    curves: dict[str, Curve]


def like_for_like(base: cfg.Config, controllers: dict[str, cfg.Controller],
                  gains: dict[str, list[cfg.Controller]], run: Callable[..., list],
                  omega_limits: tuple[float, ...] = OMEGA_LIMITS) -> LikeForLike:
    """Each of ``controllers`` on ``base``'s follower ``r2`` under each ``omega_max`` of
    ``omega_limits`` (rad/s; ``v_max`` unbounded), and each gain sweep of ``gains``
    unbounded; ``run(configs, label, fn)`` returns ``fn(config)`` of each config, in order."""
    limited = {label: [cfg.with_robot(base, "r2", controller=c,
                                      limits=cfg.Limits(omega_max=w)) for w in omega_limits]
               for label, c in controllers.items()}
    swept = {label: [cfg.with_robot(base, "r2", controller=c) for c in ctrls]
             for label, ctrls in gains.items()}
    # One task per run: these runs are few of a kind (the reference engine's), and a law's
    # gain sweep run in the parent would leave the workers idle meanwhile.
    every = [c for cs in (*limited.values(), *swept.values()) for c in cs]
    done = iter(run(every, "like for like: input limits and gain sweeps", peak_and_document))
    docs = {label: [next(done)[1] for _ in configs] for label, configs in limited.items()}
    settle = {label: [None if d["diverged"] else d["links"][0]["settle_time"] for d in ds]
              for label, ds in docs.items()}
    curves = {}
    for label, configs in swept.items():
        results = [next(done) for _ in configs]
        settles = [doc["links"][0]["settle_time"] for _, doc in results]
        curves[label] = (np.array([peak for peak, _ in results]),
                         np.array([np.nan if s is None else s for s in settles]))
    return LikeForLike(docs, settle, curves)


def peak_and_document(config: cfg.Config) -> tuple[float, dict]:
    """The follower ``r2``'s peak ``|omega|`` (rad/s) in a run of ``config``, and the run's
    metrics document (the reference engine: one run of a kind)."""
    trace = simulate(config)
    return float(np.max(np.abs(trace.inputs["r2"][:, 1]))), trace_document(trace)


def at_peak(peak: np.ndarray, st: np.ndarray, p: float) -> float | None:
    """Settle time (s) at peak input ``p`` (rad/s) along one law's gain sweep, by linear
    interpolation between its settled points; ``None`` outside their range."""
    order = np.argsort(peak)
    ok = np.isfinite(st[order])
    x, y = peak[order][ok], st[order][ok]
    return float(np.interp(p, x, y)) if len(x) and x[0] <= p <= x[-1] else None


def common_peaks(curves: dict[str, Curve]) -> list[float]:
    """Four peak inputs (rad/s, geometrically spaced) every law's gain sweep reaches; none
    if their ranges do not overlap."""
    lo = max(float(np.nanmin(p)) for p, _ in curves.values())
    hi = min(float(np.nanmax(p)) for p, _ in curves.values())
    if not lo < hi:
        return []
    return [float(x) for x in np.geomspace(lo, hi, 4)]
