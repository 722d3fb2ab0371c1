"""Leader data over a whole batch: which sample each follower holds at each of its ticks, and
the leaders' recent states to read it from.

On a link ``leader -> follower`` the leader offers sample ``k`` at its tick time
``k dt + o_l``; the link's impairment (:func:`swarm.wire.impairment.schedule`, the robots'
own rules and random streams) delivers it at ``at_k`` or loses it. At its tick ``j``
(``j dt + o_f``) the follower holds the newest sample delivered so far,

    newest_j = max {k : at_k <= j dt + o_f}    (-1: none yet),

exactly what its inbox would pull. Since the offers and the impairment's draws do not depend
on the robots' motion, a run's whole schedule is known before its first tick and is computed
at once. On an ideal link ``newest_j`` is ``j`` (the leader ticks first in the period) or
``j - 1`` (its offset wrapped past the follower's), the same in every run.

Data older than the link's ``stale_after`` is never used (the follower brakes), so a leader's
states are kept only as far back as some follower may still use them: a :class:`Ring`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from swarm import config as cfg
from swarm.sim.runs import link as link_of
from swarm.wire.impairment import link_rng, schedule

__all__ = ["Feed", "Ring"]


def _ideal(link: cfg.Link) -> bool:
    return link.latency == 0 and link.jitter == 0 and link.loss == 0 and link.burst is None


class Feed:
    """What follower ``follower`` holds of leader ``leader`` at each of its ticks, in all runs.

    Attributes
    ----------
    lag : int or None
        On an ideal link in every run: ``j - newest_j`` (0 or 1) at every tick ``j >= lag``;
        ``None`` otherwise.
    newest : numpy.ndarray or None
        ``(K, R)`` int: ``newest_j`` per tick and run (``-1``: nothing delivered yet), when
        some link of the batch is impaired.
    lost : numpy.ndarray or None
        ``(K, R)`` bool: whether the link lost the sample of tick ``k``, likewise.
    """

    def __init__(self, configs: Sequence[cfg.Config], follower: str, leader: str,
                 offsets: dict[str, float], n_ticks: int) -> None:
        c0 = configs[0]
        self.follower, self.leader = follower, leader
        dt, o_l, o_f = c0.dt, offsets[leader], offsets[follower]
        self.send_offset = o_l
        links = [link_of(c.robot(follower)) for c in configs]
        if all(_ideal(x) for x in links):
            self.lag: int | None = 0 if o_l <= o_f else 1
            self.newest = None
            self.lost = None
            return
        self.lag = None
        i = [r.id for r in c0.robots].index(follower)
        j = list(c0.robot(follower).leader_ids).index(leader)  # as FollowerRole numbers them
        sent = np.arange(n_ticks) * dt + o_l
        ticks = np.arange(n_ticks) * dt + o_f
        newest = np.empty((n_ticks, len(configs)), dtype=np.int64)
        self.lost = np.zeros((n_ticks, len(configs)), dtype=bool)
        for r, (c, link) in enumerate(zip(configs, links, strict=True)):
            at = schedule(link, link_rng(c.seed, i, j), sent)
            self.lost[:, r] = np.isinf(at)
            first = np.searchsorted(ticks, at, side="left")  # first tick j with at <= t_j
            best = np.full(n_ticks + 1, -1, dtype=np.int64)
            np.maximum.at(best, np.minimum(first, n_ticks), np.arange(n_ticks))
            newest[:, r] = np.maximum.accumulate(best[:n_ticks])
        self.newest = newest

    def at(self, j: int):
        """``newest_j`` at tick ``j``: an int on ideal links, else an int array over runs."""
        if self.newest is None:
            return j - self.lag
        return self.newest[j]

    def depth(self, dt: float, stale_after: np.ndarray, follower_offset: float) -> int:
        """Periods of the leader's history this feed may read (older data is stale)."""
        if self.newest is None:
            return self.lag + 1
        j = np.arange(len(self.newest))[:, None]
        lag = j - self.newest
        age = (j * dt + follower_offset) - (self.newest * dt + self.send_offset)
        usable = (self.newest >= 0) & (age <= stale_after)
        return int(lag[usable].max(initial=0)) + 1


class Ring:
    """Every robot's recent states over runs, kept by step.

    Robot row ``i`` runs its tick ``k`` at step ``k + sigma_i`` of the skewed batch
    (:class:`swarm.sim.batch._Batch`); the ring keeps, in slot ``step % depth``, what each
    robot published at its tick (:data:`TICK`: ``x, y, theta, v, omega``) and the inputs its
    body moved with from then on (:data:`BODY`: ``v, omega``, noisy where it has a plant),
    ``(7, depth, robots, runs)``; and apart, ``start_depth`` steps deep, its true pose at the
    period's start (:data:`START`: ``x, y, theta``), which the metrics read a block of steps at
    a time. Followers read their leaders' samples here, the metrics their leaders' true poses;
    a tick more than ``depth`` (``start_depth``) steps old is gone.
    """

    TICK, BODY, START = slice(0, 5), slice(5, 7), slice(0, 3)

    def __init__(self, depth: int, start_depth: int, sigma: np.ndarray, n_runs: int) -> None:
        self.depth, self.start_depth, self.sigma = depth, start_depth, sigma
        self.a = np.full((7, depth, len(sigma), n_runs), np.nan)
        self.starts = np.full((3, start_depth, len(sigma), n_runs), np.nan)
        self._cols = np.arange(n_runs)

    def _of(self, part: slice) -> tuple[np.ndarray, int]:
        if part is Ring.START:
            return self.starts, self.start_depth
        return self.a[part], self.depth

    def put(self, part: slice, s: int, values) -> None:
        """Store ``values`` (one ``(robots, runs)`` array per field of ``part``) at step ``s``."""
        a, depth = self._of(part)
        slot = a[:, s % depth]
        for i, v in enumerate(values):
            slot[i] = v

    def get(self, part: slice, k: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Fields ``part`` of ticks ``k`` of robot ``rows``: ``(fields, M, runs)`` for ``rows``
        ``(M,)`` and ``k`` ``(M, 1)`` (one tick per row) or ``(M, runs)``; garbage where
        ``k < 0`` (nothing delivered) or the tick has left the ring (stale data)."""
        a, depth = self._of(part)
        at = (k + self.sigma[rows][:, None]) % depth
        if at.shape == (1, 1):  # one robot, one tick: a view (read within the step only)
            return a[:, int(at[0, 0]), int(rows[0]), None, :]
        if k.shape[1] == 1:
            return a[:, at[:, 0], rows, :]
        return a[:, at, rows[:, None], self._cols]

    def start_block(self, steps: np.ndarray, shift: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Period-start poses of robot ``rows`` (``(M,)``) at steps ``steps + shift`` (``(B,)``
        plus ``(M,)``): ``(3, B, M, runs)``."""
        return self.starts[:, (steps[:, None] + shift[None, :]) % self.start_depth,
                           rows[None, :]]
