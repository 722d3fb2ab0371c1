"""What a batch keeps per tick, and the results built from it.

:class:`Logs` holds the errors every batch needs for its metrics (and estimate errors where a
follower estimates), and with ``trace`` everything :class:`~swarm.rundata.trace.Trace` carries:
poses, inputs, saturation, statuses (as int8 codes, :data:`STATUSES`) and the age of the
leader data used. :meth:`Logs.results` turns them into each run's metrics document or trace.
Kept apart from :mod:`swarm.sim.batch`, which steps the batch and writes here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm.rundata.metrics import document, link_metrics
from swarm.rundata.trace import LinkTrace, Trace
from swarm.wire.status import STATUSES

__all__ = ["Logs"]

# The per-tick log's status codes (int8) are swarm.wire.status's (STATUSES, CODE).
BLOCK = 16  # runs made contiguous at a time for their metrics (8 MB at 30 s and 1 kHz)


class Logs:
    """What a batch keeps per tick: errors for the metrics; with ``trace``, all of it.

    The batch is skewed (robot ``i`` runs its tick ``k`` at step ``k + sigma_i``), so each log
    is kept by step, ``(steps, members, runs, ...)`` per squad, and each follower's view of
    it (``err[fid]`` and the others) is its ticks ``0 .. K - 1``: the slice from its skew on.
    """

    def __init__(self, batch: Any, n_ticks: int) -> None:
        self.batch, n = batch, batch.n_runs
        steps = n_ticks + batch.sigma_max
        self.full = batch.trace

        # Every step writes every log (garbage outside a robot's ticks, outside its view), so
        # the logs start empty: filling them costs a pass over memory the size of the logs.
        def per_squad(shape: tuple, dtype=float, only=None) -> tuple[dict, dict]:
            logs, views = {}, {}
            for sq in batch.squads:
                if only is not None and not only(sq):
                    continue
                logs[sq] = np.empty((steps, len(sq.members), n, *shape), dtype=dtype)
                for j, m in enumerate(sq.members):
                    views[m.id] = logs[sq][m.sigma:m.sigma + n_ticks, j]
            return logs, views

        def per_robot(width: int) -> tuple[np.ndarray, dict]:
            log = np.empty((steps, len(batch.ids), n, width))
            return log, {rid: log[batch.sigma[i]:batch.sigma[i] + n_ticks, i]
                         for i, rid in enumerate(batch.ids)}

        self._err, self.err = per_squad((2,))
        self._est, self.est = per_squad((2,), only=lambda sq: sq.estimator is not None)
        if self.full:
            self._poses, self.poses = per_robot(3)
            self._u, self.u = per_robot(2)
            self._sat, self.sat = per_squad((), bool)
            self._status, self.status = per_squad((), np.int8)
            self._age, self.age = per_squad(())

    def period(self, s: int) -> None:
        """Every robot's true pose at the start of its period of step ``s`` (traces only)."""
        if self.full:
            b = self.batch
            self._poses[s] = np.stack((b.x, b.y, b.th), axis=-1)

    def errors(self, squad: Any, s0: int, s1: int, e: tuple) -> None:
        """The errors of steps ``s0 .. s1``, each ``(B, M R)``."""
        shape = (s1 - s0 + 1, *self._err[squad].shape[1:3])
        self._err[squad][s0:s1 + 1, ..., 0] = np.reshape(e[0], shape)
        self._err[squad][s0:s1 + 1, ..., 1] = np.reshape(e[1], shape)

    def inputs(self, s: int, v: np.ndarray, w: np.ndarray) -> None:
        if self.full:
            self._u[s, ..., 0], self._u[s, ..., 1] = v, w

    def estimate(self, squad: Any, s: int, d: tuple, ran: np.ndarray) -> None:
        shape = self._est[squad].shape[1:3]
        self._est[squad][s, ..., 0] = np.reshape(np.where(ran, d[0], np.nan), shape)
        self._est[squad][s, ..., 1] = np.reshape(np.where(ran, d[1], np.nan), shape)

    def follower_trace(self, squad: Any, s: int, sat, status, oldest) -> None:
        shape = self._sat[squad].shape[1:3]
        self._sat[squad][s] = np.reshape(np.broadcast_to(sat, (shape[0] * shape[1],)), shape)
        self._status[squad][s] = np.reshape(status, shape)
        self._age[squad][s] = np.reshape(np.broadcast_to(oldest, (shape[0] * shape[1],)), shape)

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
                    coded = self.status[fid][:n, r].tolist()
                    lost = [feed.lost[:n, r].mean() if feed.lost is not None else 0.0
                            for feed in f.feeds]
                    links.append(LinkTrace(fid, f.leader_ids, f.scheme, errors, est,
                                           self.sat[fid][:n, r],
                                           [STATUSES[c] for c in coded], self.age[fid][:n, r],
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
