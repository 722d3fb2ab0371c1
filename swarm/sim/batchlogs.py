"""What a batch keeps per tick, and the results built from it.

:class:`Logs` holds the errors every batch needs for its metrics (and estimate errors where a
follower estimates), and with ``trace`` everything :class:`~swarm.sim.engine.Trace` carries:
poses, inputs, saturation, statuses (as int8 codes, :data:`STATUSES`) and the age of the
leader data used. :meth:`Logs.results` turns them into each run's metrics document or trace.
Kept apart from :mod:`swarm.sim.batch`, which steps the batch and writes here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm.model import formation
from swarm.sim.engine import LinkTrace, Trace
from swarm.sim.metrics import document, link_metrics
from swarm.wire.status import Status

# Status codes of the per-tick log (int8), in the order of STATUSES.
STATUSES = (Status.OK, Status.NEAR_SINGULAR, Status.NON_FINITE_COMMAND, Status.WAITING,
            Status.STALE, Status.FAULT)
OK, NEAR, NONFINITE, WAITING, STALE = range(5)


_CODE = {Status.OK: OK, Status.NEAR_SINGULAR: NEAR}
BLOCK = 16  # runs made contiguous at a time for their metrics (8 MB at 30 s and 1 kHz)


def codes(status) -> np.ndarray | int:
    """A brain's status (one for all runs, or strings over runs) as the log's int8 codes."""
    if isinstance(status, Status):  # the common case: one status for every run
        return _CODE.get(status, NONFINITE)
    return np.where(np.asarray(status) == Status.OK, OK,
                    np.where(np.asarray(status) == Status.NEAR_SINGULAR, NEAR, NONFINITE)
                    ).astype(np.int8)


class Logs:
    """What a batch keeps per tick: errors for the metrics; with ``trace``, all of it."""

    def __init__(self, batch: Any, n_ticks: int) -> None:
        self.batch, n = batch, batch.n_runs
        shape = (n_ticks, n)
        self.err = {f: np.full((*shape, 2), np.nan) for f in batch.followers}
        self.est = {f: np.full((*shape, 2), np.nan)
                    for f, fo in batch.followers.items() if fo.estimator is not None}
        self.full = batch.trace
        if self.full:
            self.poses = {r: np.full((*shape, 3), np.nan) for r in batch.robots}
            self.u = {r: np.full((*shape, 2), np.nan) for r in batch.robots}
            self.sat = {f: np.zeros(shape, dtype=bool) for f in batch.followers}
            self.status = {f: np.zeros(shape, dtype=np.int8) for f in batch.followers}
            self.age = {f: np.full(shape, np.nan) for f in batch.followers}
        self._k = -1

    def period(self, k: int) -> None:
        """Errors (and poses) at the period's start, from every robot's true pose."""
        batch = self.batch
        if self.full:
            for rid in batch.robots:
                self.poses[rid][k] = np.stack(batch.pose(rid), axis=-1)
        for fid, f in batch.followers.items():
            q = formation.measure(f.relation, batch.pose(fid),
                                  [batch.pose(lid) for lid in f.leader_ids], np)
            e = formation.errors(f.relation, q, np)
            self.err[fid][k, :, 0], self.err[fid][k, :, 1] = e

    def diverged(self, f: Any, k: int) -> np.ndarray:
        """Runs whose errors of tick ``k`` are not finite or past the divergence bounds."""
        e = self.err[f.id][k]
        b0, b1 = formation.divergence_bounds(f.relation)
        return ~((np.abs(e[:, 0]) <= b0) & (np.abs(e[:, 1]) <= b1))  # NaN compares False

    def inputs(self, rid: str, k: int, v, w) -> None:
        if self.full:
            self.u[rid][k, :, 0], self.u[rid][k, :, 1] = v, w

    def follower(self, f: Any, k, own, batch, ran, sat, status, estimate) -> None:
        if self.full:
            self.sat[f.id][k] = sat & ran
            self.status[f.id][k] = status
        if estimate is None:
            return
        leaders = [batch.pose_at(lid, f.offset) for lid in f.leader_ids]
        q = formation.measure(f.relation, own, leaders, np)
        d0, d1 = formation.difference(f.relation, estimate, q, np)
        self.est[f.id][k, :, 0] = np.where(ran, d0, np.nan)
        self.est[f.id][k, :, 1] = np.where(ran, d1, np.nan)

    def _block(self, fid: str, r: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Errors (and estimate errors) of runs ``r .. r + BLOCK`` as ``(run, tick, 2)``, each
        run's ticks contiguous: the logs hold a tick's runs side by side, and the metrics of
        one run read through them 16 times slower than through a copy."""
        def runs_first(log: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(log[:, r:r + BLOCK].transpose(1, 0, 2))
        return runs_first(self.err[fid]), \
            runs_first(self.est[fid]) if fid in self.est else None

    def results(self, end: np.ndarray, diverged: np.ndarray) -> list:
        """Each run's document (or Trace) from its ticks up to ``end`` (its last, inclusive)."""
        batch, out = self.batch, []
        c0 = batch.configs[0]
        dt = batch.dt
        block: dict[str, tuple] = {}
        for r, config in enumerate(batch.configs):
            n = int(end[r]) + 1
            t = np.arange(n) * dt
            links = []
            if not self.full and r % BLOCK == 0:
                block = {fid: self._block(fid, r) for fid in batch.followers}
            for fid, f in batch.followers.items():
                if self.full:
                    errors = self.err[fid][:n, r]
                    est = self.est[fid][:n, r] if fid in self.est else None
                    codes = self.status[fid][:n, r].tolist()
                    lost = [feed.lost[:n, r].mean() if feed.lost is not None else 0.0
                            for feed in f.feeds]
                    links.append(LinkTrace(fid, f.leader_ids, f.scheme, errors, est,
                                           self.sat[fid][:n, r],
                                           [STATUSES[c] for c in codes], self.age[fid][:n, r],
                                           float(np.mean(lost))))
                else:
                    err_b, est_b = block[fid]
                    errors = err_b[r % BLOCK, :n]
                    est = None if est_b is None else est_b[r % BLOCK, :n]
                    links.append({"follower": fid, "leaders": list(f.leader_ids),
                                  "scheme": f.scheme,
                                  **link_metrics(t, errors, f.scheme, config.duration, est)})
            if not self.full:
                out.append(document(config.name, config.duration, bool(diverged[r]), links))
                continue
            targets = {fid: tuple(float(np.broadcast_to(x, (batch.n_runs,))[r])
                                  for x in f.relation.target)
                       for fid, f in batch.followers.items()}
            out.append(Trace(config.name, config.duration, c0.d, t,
                             {rid: p[:n, r] for rid, p in self.poses.items()},
                             {rid: u[:n, r] for rid, u in self.u.items()},
                             links, targets, bool(diverged[r])))
        return out
