"""Followers of one brain structure, stacked: one array operation serves all of them.

A squad is the followers of a batch that share a :func:`swarm.sim.runs.brain_kind` (scheme,
law, observer, saturation mode). Their ``(follower, run)`` pairs are the columns of one brain
(member-major: member ``m``'s runs are columns ``m R .. (m + 1) R``), so a chain of ten l-l
followers costs about what one costs: numpy's call overhead, not arithmetic, sets the pace of
a follower's tick on arrays of a hundred runs.

Members may sit at different depths of the follow graph. The batch is *skewed*
(:class:`swarm.sim.batch._Batch`): at step ``s`` member ``m`` runs its tick
``k_m = s - sigma_m``, where ``sigma_m`` exceeds the skew of each of its leaders, so that every
sample it may read (the leader's tick ``k_m`` or older) was computed at an earlier step. A
member outside its ticks (``k_m < 0`` before its first, ``k_m >= K`` after its last) runs
inactive: its brain's state and noise stream stay untouched and the batch does not move it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm import config as cfg
from swarm.agent import rule
from swarm.model import formation
from swarm.model.formation import Relation
from swarm.model.unicycle import Pose, advance
from swarm.model.xp import ARRAY
from swarm.sim import runs
from swarm.sim.links import Feed, Ring
from swarm.wire.status import codes

__all__ = ["Member", "Squad"]


class Member:
    """One follower of a squad: where it sits, what it reads, and its own view of the logs."""

    def __init__(self, configs: Sequence[cfg.Config], rid: str, row: int, sigma: int,
                 offset: float, feeds: list[Feed]) -> None:
        self.id, self.row, self.sigma, self.offset, self.feeds = rid, row, sigma, offset, feeds
        robot = configs[0].robot(rid)
        self.leader_ids = list(robot.leader_ids)
        self.scheme = robot.relation.scheme
        self.relation: Relation = runs.relation(runs.of(configs, rid))


class _Slot:
    """Leader slot ``j`` (the first, or the second of an l-l follower) of every member."""

    def __init__(self, members: list[Member], j: int, rows: dict[str, int], n_ticks: int,
                 n_runs: int) -> None:
        feeds = [m.feeds[j] for m in members]
        self.rows = np.array([rows[f.leader] for f in feeds])
        self.send = np.array([[f.send_offset] for f in feeds])  # (M, 1) s
        self.ideal = all(f.lag is not None for f in feeds)
        if self.ideal:
            self.lag = np.array([[f.lag] for f in feeds])
            self.newest_all = None
        else:  # (M, K, R): each member's schedule, ideal ones written out
            self.newest_all = np.empty((len(feeds), n_ticks, n_runs), dtype=np.int64)
            for i, f in enumerate(feeds):
                self.newest_all[i] = f.newest if f.newest is not None else \
                    (np.arange(n_ticks) - f.lag)[:, None]
        self.steady: tuple | None = None  # set by the squad: its ideal ages, tabled

    def newest(self, k: np.ndarray) -> np.ndarray:
        """Each member's newest sample at its tick ``k`` (clipped to its ticks): ``(M, 1)`` on
        ideal links, ``(M, R)`` otherwise."""
        if self.ideal:
            return k[:, None] - self.lag
        return self.newest_all[np.arange(len(k)), k]


class Squad:
    """Followers of one brain structure over runs: their stacked brain, feeds and limits."""

    def __init__(self, configs: Sequence[cfg.Config], members: list[Member],
                 rows: dict[str, int], sigma: np.ndarray, n_ticks: int) -> None:
        c0 = configs[0]
        self.members, self.n_runs, self.n_ticks = members, len(configs), n_ticks
        self.dt, self.d = c0.dt, c0.d
        self.scheme = members[0].scheme
        cols = [(c, m.id) for m in members for c in configs]
        self.rows = np.array([m.row for m in members])
        # The members' rows of the batch's (robots, runs) arrays: a slice where they are
        # consecutive (a chain's followers of one kind usually are), so reading and writing
        # them takes no copy.
        r0 = int(self.rows[0])
        consecutive = bool((self.rows == np.arange(r0, r0 + len(members))).all())
        self.take = slice(r0, r0 + len(members)) if consecutive else self.rows
        self.sigma = np.array([m.sigma for m in members])
        self.offset = np.array([m.offset for m in members])
        self.slots = [_Slot(members, j, rows, n_ticks, len(configs))
                      for j in range(len(members[0].feeds))]
        link = runs.link
        self.stale_after = runs.column(cols, lambda r: link(r).stale_after)
        self.stale_min = float(self.stale_after.min())
        self.predict = np.array([link(c.robot(rid)).predict for c, rid in cols])
        self.predict_all = bool(self.predict.all())
        self.decel = runs.column(cols, lambda r: runs.limits(r).brake_decel)
        self.alpha = runs.column(cols, lambda r: runs.limits(r).brake_alpha)
        self.relation = runs.relation(cols)
        self.bounds = formation.divergence_bounds(self.relation)
        self.brain = runs.brain(cols)
        self.estimator = getattr(self.brain, "estimator", None)
        # On ideal links, once every member is past its first ticks, nothing is waiting and
        # (unless a stale_after is shorter than a phase) nothing is stale: each tick's ages
        # are tabled ahead, by the very arithmetic of the full path (a run's bits must not
        # depend on which path its batch takes), with whether any needs predicting.
        self._lag_max = max((int(slot.lag.max()) for slot in self.slots if slot.ideal), default=0)
        self._members = np.arange(len(members))
        ticks = np.arange(n_ticks)[:, None]
        for slot in self.slots:
            if slot.ideal:
                table = (ticks * self.dt + self.offset) - ((ticks - slot.lag[:, 0]) * self.dt
                                                           + slot.send[:, 0])  # (K, M) s
                late = self._spread(table[self._lag_max:].max(axis=0, initial=-np.inf))
                if not (late > self.stale_after).any():
                    slot.steady = (table, bool((table > 0).any()))
        # Where each member's leaders' period-start poses of the member's tick sit in the
        # ring, relative to the member's own step: sigma_leader - sigma_member.
        self._no_shift = np.zeros(len(members), dtype=np.int64)
        self._leader_starts = []
        for j in range(len(members[0].feeds)):
            rows_j = np.array([rows[m.feeds[j].leader] for m in members])
            self._leader_starts.append((sigma[rows_j] - self.sigma, rows_j))

    def ticks(self, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Each member's tick at step ``s``, whether it is one of its ticks, the tick clipped to
        its ticks (to index with) and whether every member is within its ticks."""
        k = s - self.sigma
        live = (k >= 0) & (k < self.n_ticks)
        every = bool(live.all())
        return k, live, k if every else np.clip(k, 0, self.n_ticks - 1), every

    def _spread(self, per_member: np.ndarray) -> np.ndarray:
        """A value per member (``(M,)`` or ``(M, 1)``) over its columns: ``(M R,)``, or ``(1,)``
        (broadcasting) for a squad of one."""
        flat = np.reshape(per_member, -1)
        return flat if len(flat) == 1 else np.repeat(flat, self.n_runs)

    def errors(self, s0: int, s1: int, ring: Ring) -> tuple[tuple, np.ndarray, np.ndarray]:
        """True formation errors at the start of each member's periods of steps ``s0 .. s1``
        (from the ring's period-start poses, a block of steps at once: the errors feed nothing
        back), and which runs they put past the divergence bounds.

        Returns ``((e0, e1), bad, k)``: the errors ``(B, M R)``, ``bad`` ``(B, M, R)`` (only
        within each member's ticks) and each member's tick at each step ``(B, M)``.
        """
        steps = np.arange(s0, s1 + 1)
        k = steps[:, None] - self.sigma[None, :]
        live = (k >= 0) & (k < self.n_ticks)
        b = len(steps)
        own = Pose(*ring.start_block(steps, self._no_shift, self.rows).reshape(3, b, -1))
        leaders = [Pose(*ring.start_block(steps, shift, rows).reshape(3, b, -1))
                   for shift, rows in self._leader_starts]
        q = formation.measure(self.relation, own, leaders, ARRAY)
        e = formation.errors(self.relation, q, ARRAY)
        b0, b1 = self.bounds
        bad = ~((np.abs(e[0]) <= b0) & (np.abs(e[1]) <= b1))  # NaN compares False
        return e, bad.reshape(b, len(self.members), -1) & live[:, :, None], k

    def tick(self, s: int, at: Sequence[np.ndarray], batch: Any, end: np.ndarray,
             logs: Any) -> tuple[np.ndarray, np.ndarray]:
        """This step's inputs of every member in every run (the robot's FollowerRole.tick,
        over columns): ``(v, w)``, each ``(M, R)``.

        The leaders' samples come from the ring, as the feeds schedule them; a column with no
        sample yet (``waiting``) or a stale one brakes, the others run the brain. On ideal
        links the sample's age is one number per member, which spares the per-run tests where
        nothing can be stale.
        """
        n_members, n = len(self.members), self.n_runs
        k, live_m, kc, every = self.ticks(s)
        # True: every column is within its ticks and before its run's end (the common case).
        alive = True if every and k.max() <= end.min() else \
            ((k[:, None] <= end[None, :]) & live_m[:, None]).reshape(-1)
        views, code, trouble, oldest = [], rule.OK, False, -np.inf
        ring = batch.ring
        steady = every and not logs.full and int(k.min()) >= self._lag_max
        for slot in self.slots:
            newest = slot.newest(kc)
            sample = ring.get(Ring.TICK, newest, slot.rows).reshape(5, -1)
            if steady and slot.steady is not None:
                table, to_predict = slot.steady
                age = self._spread(table[kc, self._members])
            else:
                t = (kc * self.dt + self.offset)[:, None]  # (M, 1) s
                age = t - (newest * self.dt + slot.send)  # (M, 1) or (M, R)
                waiting = newest < 0
                if age.shape[1] == 1:
                    age, waiting = self._spread(age), self._spread(waiting)
                else:
                    age, waiting = age.reshape(-1), waiting.reshape(-1)
                if logs.full:
                    oldest = np.maximum(oldest, np.where(waiting, np.nan, age))
                # Where nothing can be waiting or stale, the rule's answer is known: ok.
                if not slot.ideal or waiting.any() or age.max() > self.stale_min:
                    code = rule.first(code, rule.trouble(age, waiting, self.stale_after,
                                                         xp=ARRAY), ARRAY)
                    trouble = code != rule.OK
                to_predict = not slot.ideal or age.max() > 0  # else a sample of this instant
            pose = Pose(*sample[:3])
            views.append(rule.view(pose, sample[3], sample[4], age,
                                   (self.predict_all or self.predict) if to_predict else False,
                                   self.d, ARRAY))
        own = Pose(*(a[self.take].reshape(-1) for a in at))
        ran = alive if trouble is False else ~trouble & alive
        v, w, cmd = rule.act(
            self.brain, own, views, ran,
            lambda: (batch.v[self.take].reshape(-1), batch.w[self.take].reshape(-1)),
            self.decel, self.alpha, self.dt, ARRAY, live=lambda: self._spread(live_m))
        if logs.full:
            status = np.where(ran, codes(cmd.status), np.broadcast_to(code, (n_members * n,)))
            logs.follower_trace(self, s, cmd.saturated & ran, status, oldest)
        if cmd.estimate is not None:
            logs.estimate(self, s, self._estimate_errors(kc, own, cmd.estimate, ring), ran)
        return np.reshape(v, (n_members, n)), np.reshape(w, (n_members, n))

    def _estimate_errors(self, k: np.ndarray, own: Pose, estimate, ring: Ring) -> tuple:
        """The estimate's error against the true pair at each member's tick: the leader's
        true pose then, moved on from its tick (or, where the leader ticks later in the
        period, from the period's start) with the inputs its body held."""
        slot = self.slots[0]
        here = ring.get(slice(0, 7), k[:, None], slot.rows)
        here_start = ring.get(Ring.START, k[:, None], slot.rows)
        before = ring.get(Ring.BODY, np.maximum(k - 1, 0)[:, None], slot.rows)
        after = self.offset - slot.send[:, 0]  # s from the leader's tick to ours
        ticked = (after >= 0)[:, None]  # the leader has ticked in this period
        start = np.where(ticked[None], here[Ring.TICK][:3], here_start)
        held = np.where((k > 0)[None, :, None], before, 0.0)  # inputs before tick 0
        body = np.where(ticked[None], here[Ring.BODY], held)
        ahead = np.broadcast_to(np.where(ticked, after[:, None], self.offset[:, None]),
                                start[0].shape)
        moved = advance(*start, *body, ahead, self.d, ARRAY)
        truth = Pose(*(np.where(ahead == 0, a, b).reshape(-1)
                       for a, b in zip(start, moved, strict=True)))
        q = formation.measure(self.relation, own, [truth], ARRAY)
        return formation.difference(self.relation, estimate, q, ARRAY)
