"""The batch simulator: many independent runs of one formation, advanced together as arrays.

Every quantity of a robot (pose, inputs, its brain's state) is an array over the runs of the
batch; the laws, observers, saturation, braking, prediction and kinematics are the kernels the
robot processes run (:mod:`swarm.model.xp`: numpy here, floats there), and the links apply the
robots' impairment rules and random streams (:mod:`swarm.sim.links`). Sweeps and studies run
it (:func:`documents` picks it where enough runs share a structure); a run gives the same
result alone and in any batch.

Time, as in a distributed run: robot ``i`` ticks at ``k dt + o_i`` (its phase in the follow
graph, :func:`swarm.agent.phase.tick_offsets`). Each robot's period is integrated in two
parts with its inputs held, from ``k dt`` to its tick with the previous inputs and from there
to ``(k + 1) dt`` with the new ones. At its tick a leader takes its profile's inputs; a
follower takes the newest delivered sample of each leader, brakes if it has none
(``waiting``) or it is older than ``stale_after`` (``stale``), else predicts it forward
(``predict = true``), measures, estimates, applies its law and saturates. Its state goes into
the ring (:class:`swarm.sim.links.Ring`) for its own followers.

The loop is skewed, a wavefront down the follow graph: at step ``s`` robot ``i`` runs its
tick ``s - sigma_i``, one step behind its deepest leader, so every sample a follower may use
was computed at an earlier step, and all followers of one brain structure, at any depth, run
as one stacked array (:mod:`swarm.sim.squad`). A ten-robot chain then costs two brain calls a
step instead of nine; no run's numbers change, only the order they are computed in.

The formation errors of the metrics are taken from the true poses at ``k dt``, an estimate is
compared with the truth at its follower's tick, and a run stops counting (``diverged``) after
the first tick where an error is not finite or a distance error exceeds ten times its target
(docs/design.md section 5). :func:`swarm.sim.engine.simulate` runs the robots' own role objects on
simulated time instead, one run at a time: the reference this engine is held equal to, what
``swarm sim`` runs (a lone run is faster there) and the engine that feeds recordings.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from swarm import config as cfg
from swarm.agent.phase import tick_offsets
from swarm.control.saturation import brake
from swarm.model.plant import actual_inputs
from swarm.model.unicycle import advance
from swarm.model.xp import ARRAY
from swarm.rundata.metrics import trace_document
from swarm.sim import runs
from swarm.sim.batchlogs import Logs
from swarm.sim.engine import simulate
from swarm.sim.links import Feed, Ring
from swarm.sim.squad import Member, Squad
from swarm.sim.streams import NormalStreams, plant_seed

__all__ = ["simulate_batch", "worth_batching", "documents"]


def simulate_batch(configs: Sequence[cfg.Config], trace: bool = False,
                   progress: Callable[[float], None] | None = None) -> list:
    """Run configs of one structure (:func:`swarm.sim.runs.structure`) together.

    Parameters
    ----------
    configs : sequence of Config
        The runs, all of one structure.
    trace : bool
        Return each run's :class:`~swarm.rundata.trace.Trace` (poses, inputs, errors, statuses
        per tick) instead of its metrics document; costs memory in proportion to runs times
        ticks times robots.
    progress : callable, optional
        Called now and then with the fraction of the run done.

    Returns
    -------
    list
        One metrics document (docs/design.md section 5) or Trace per config, in order.
    """
    if not configs:
        return []
    keys = {runs.structure(c) for c in configs}
    if len(keys) != 1:
        raise ValueError("a batch holds configs of one structure; see swarm.sim.runs.group")
    with np.errstate(all="ignore"):  # diverging runs overflow; they are flagged, not raised
        return _Batch(list(configs), trace).run(progress)


LOG_BUDGET = 1 << 30  # bytes of per-tick error logs one batch may hold


def worth_batching(config: cfg.Config, n_runs: int) -> bool:
    """Whether ``n_runs`` runs of ``config``'s structure go faster as one batch than one by
    one on the reference engine. Measured (process time per run, batch over reference, at
    f749fc5): Exp 2 with the paper's law 2.4 at 1 run, 1.2 at 2, 0.61 at 4; the LQR 6.1, 1.5
    at 4, 0.81 at 8, the Luenberger observer 6.6, 1.4 at 4, 0.73 at 8 (their per-run kernels
    are long on arrays); an EKF (filterpy is slow) 0.97 at 1 run at 100 Hz but 1.8 at 1000 Hz,
    0.95 at 2; triangle_strip(10) 1.0 at 1 run, 0.54 at 2 (its followers run stacked)."""
    followers = config.followers()
    if len(followers) >= 3 or any(isinstance(r.observer, cfg.EKF) for r in followers):
        return n_runs >= 2
    slow = any(isinstance(runs.controller(r), cfg.LQR) or isinstance(r.observer, cfg.Luenberger)
               for r in followers)
    return n_runs >= (8 if slow else 4)


def documents(configs: Sequence[cfg.Config],
              progress: Callable[[float], None] | None = None) -> list[dict]:
    """Metrics documents of any configs, in input order: each structure's runs in batches
    whose per-tick logs stay within :data:`LOG_BUDGET`, or run by run on the reference engine
    where too few share a structure for arrays to pay (:func:`worth_batching`); either gives
    the same document to rounding. ``progress``, if given, is called now and then with the
    number of runs done so far (a fraction of a batch's runs while it runs)."""
    out: list = [None] * len(configs)
    done = 0
    tell = progress or _ignore
    for members in runs.group(configs):
        c0 = configs[members[0]]
        if not worth_batching(c0, len(members)):
            for j in members:
                out[j] = trace_document(simulate(configs[j]))
                done += 1
                tell(done)
            continue
        logs = sum(1 + (r.observer is not None and not isinstance(r.observer, cfg.NoObserver))
                   for r in c0.followers())
        per_run = 16 * logs * (int(round(c0.duration * c0.rate)) + 1)
        size = max(1, LOG_BUDGET // max(1, per_run))
        for i in range(0, len(members), size):
            part = members[i:i + size]
            step = None if progress is None else _part(progress, done, len(part))
            docs = simulate_batch([configs[j] for j in part], progress=step)
            for j, doc in zip(part, docs, strict=True):
                out[j] = doc
            done += len(part)
            tell(done)
    return out


def _part(progress: Callable[[float], None], before: int, n: int) -> Callable[[float], None]:
    """A batch's fraction done as runs done of the whole, ``before`` runs done before it."""
    return lambda fraction: progress(before + fraction * n)


def _ignore(_: float) -> None:
    pass


class _Batch:
    """The runs' state: every robot's pose and inputs stacked, ``(robots, runs)`` each.

    The batch is skewed: at step ``s`` robot ``i`` runs its tick ``k_i = s - sigma_i``, a
    leader's ``sigma`` 0 and a follower's one more than its deepest leader's, so that each
    follower reads samples computed at earlier steps and the followers of one brain structure
    at any depths tick together (:mod:`swarm.sim.squad`). Each robot's kinematics is its own,
    so the skew changes no run's numbers, only the order they are computed in.
    """

    def __init__(self, configs: list[cfg.Config], trace: bool) -> None:
        c0 = configs[0]
        self.configs, self.trace = configs, trace
        self.n_runs = n = len(configs)
        self.dt, self.d = c0.dt, c0.d
        self.n_ticks = int(round(c0.duration * c0.rate)) + 1
        offsets = tick_offsets(c0)
        order = [c0.robot(rid) for rid in c0.topological_order()]
        self.ids = [r.id for r in order]
        rows = {rid: i for i, rid in enumerate(self.ids)}
        poses = np.array([[c.robot(r.id).pose for c in configs] for r in order], dtype=float)
        self.x, self.y, self.th = (poses[:, :, i].copy() for i in range(3))
        self.v, self.w = np.zeros((len(order), n)), np.zeros((len(order), n))  # commanded
        self.tv, self.tw = np.zeros((len(order), n)), np.zeros((len(order), n))  # moved with
        self.bodies = {rows[r.id]: _Body(configs, r.id) for r in order if r.plant is not None}
        self.offsets = np.array([[offsets[r.id]] for r in order])
        self.leaders = [(rows[r.id], _LeaderInputs(r, offsets[r.id], c0.dt, self.n_ticks,
                                                   runs.limits(r)))
                        for r in order if r.leader]
        sigma = {r.id: 0 for r in order if r.leader}
        feeds, depth = {}, 1
        for r in order:
            if r.follow is None:
                continue
            feeds[r.id] = [Feed(configs, r.id, lid, offsets, self.n_ticks)
                           for lid in r.leader_ids]
            sigma[r.id] = 1 + max(sigma[lid] for lid in r.leader_ids)
            stale_after = runs.column(runs.of(configs, r.id), lambda x: runs.link(x).stale_after)
            for feed in feeds[r.id]:
                depth = max(depth, sigma[r.id] - sigma[feed.leader] + 1
                            + feed.depth(c0.dt, stale_after, offsets[r.id]))
        self.sigma = np.array([sigma[rid] for rid in self.ids])
        self.sigma_max = int(self.sigma.max())
        # Errors are computed a block of steps at a time (Squad.errors); the period-start poses
        # are kept that long, plus the skews. A block's temporaries stay near 32 MB.
        self.block = max(1, min(16, (1 << 22) // (len(order) * n)))
        self.ring = Ring(depth, self.block + self.sigma_max + 1, self.sigma, n)
        self.followers = {rid: Member(configs, rid, rows[rid], sigma[rid], offsets[rid], f)
                          for rid, f in feeds.items()}
        kinds: dict[tuple, list[Member]] = {}
        for rid, m in self.followers.items():
            kinds.setdefault(runs.brain_kind(c0.robot(rid)), []).append(m)
        self.squads = [Squad(configs, members, rows, self.sigma, self.n_ticks)
                       for members in kinds.values()]

    def run(self, progress) -> list:
        n_ticks, dt, n = self.n_ticks, self.dt, self.n_runs
        logs = Logs(self, n_ticks)
        end = np.full(n, n_ticks - 1)  # each run's last tick: the first one that diverged
        diverged = np.zeros(n, dtype=bool)
        steps = n_ticks + self.sigma_max
        every = max(1, steps // 100)
        first = 0  # the first step whose errors are not yet computed
        movers = bool((self.offsets > 0).any())
        for s in range(steps):
            k = s - self.sigma
            live = (k >= 0) & (k < n_ticks)
            # Every robot past its first tick to its period's start, with its last inputs (from
            # its tick, at its offset); a robot before its first tick stands still.
            moving = live & (k >= 1)
            if moving.any():
                moved = advance(self.x, self.y, self.th, self.tv, self.tw, dt - self.offsets,
                                self.d, ARRAY)
                if moving.all():
                    self.x, self.y, self.th = moved
                else:
                    rows = moving[:, None]
                    self.x, self.y, self.th = (np.where(rows, a, b) for a, b in
                                               zip(moved, (self.x, self.y, self.th),
                                                   strict=True))
            self.ring.put(Ring.START, s, (self.x, self.y, self.th))
            logs.period(s)
            # Each robot's pose at its tick: its inputs are held until then. A robot that ticks
            # at the period's start steps by 0, exactly (as does one before its first tick).
            at_tick = advance(self.x, self.y, self.th, self.tv, self.tw, self.offsets, self.d,
                              ARRAY) if movers else (self.x, self.y, self.th)
            v, w = self.v.copy(), self.w.copy()
            for i, inputs in self.leaders:
                if live[i]:
                    v[i], w[i] = inputs.at(k[i])
            for sq in self.squads:
                v[sq.take], w[sq.take] = sq.tick(s, at_tick, self, end, logs)
            tv, tw = (v.copy(), w.copy()) if self.bodies else (v, w)  # what the bodies move with
            for i, body in self.bodies.items():
                if live[i]:
                    tv[i], tw[i] = body(v[i], w[i])
            rows = live[:, None]
            if live.all():
                self.x, self.y, self.th = at_tick
                self.v, self.w, self.tv, self.tw = v, w, tv, tw
            else:
                self.x, self.y, self.th = (np.where(rows, a, b) for a, b in
                                           zip(at_tick, (self.x, self.y, self.th), strict=True))
                self.v, self.w = np.where(rows, v, self.v), np.where(rows, w, self.w)
                self.tv, self.tw = np.where(rows, tv, self.tv), np.where(rows, tw, self.tw)
            logs.inputs(s, self.v, self.w)
            self.ring.put(Ring.TICK, s, (self.x, self.y, self.th, self.v, self.w))
            self.ring.put(Ring.BODY, s, (self.tv, self.tw))
            if s - first + 1 == self.block or s == steps - 1:
                end, diverged = self._errors(first, s, logs, end, diverged)
                first = s + 1
                if s >= int(end.max()) + self.sigma_max:  # every robot past every run's end
                    break
            if progress is not None and s % every == 0:
                progress(s / (steps - 1) if steps > 1 else 1.0)
        if progress is not None:
            progress(1.0)
        return logs.results(end, diverged)

    def _errors(self, s0: int, s1: int, logs: Logs, end: np.ndarray, diverged: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The errors of steps ``s0 .. s1`` into the logs, and each run's end (its first tick
        past the divergence bounds) and verdict with them. A run found diverged a block late
        has run on meanwhile; nothing after its end is kept."""
        for sq in self.squads:
            e, bad, k = sq.errors(s0, s1, self.ring)
            logs.errors(sq, s0, s1, e)
            if bad.any():
                end = np.minimum(end, np.where(bad, k[:, :, None], self.n_ticks).min(axis=(0, 1)))
                diverged = diverged | bad.any(axis=(0, 1))
        return end, diverged


class _Body:
    """A robot's plant over runs (:class:`swarm.config.Plant`): the inputs its body applies."""

    def __init__(self, configs: list[cfg.Config], rid: str) -> None:
        def col(get):
            return runs.column(runs.of(configs, rid), lambda r: get(r.plant))

        self.scale = (col(lambda p: p.scale[0]), col(lambda p: p.scale[1]))
        self.noise = (col(lambda p: p.noise[0]), col(lambda p: p.noise[1]))
        self.noisy = (self.noise[0] > 0) | (self.noise[1] > 0)
        index = [r.id for r in configs[0].robots].index(rid)
        self.streams = NormalStreams([plant_seed(c.seed, index) for c in configs])

    def __call__(self, v, w) -> tuple[np.ndarray, np.ndarray]:
        z_v, z_w = self.streams.draw(self.noisy), self.streams.draw(self.noisy)
        return actual_inputs(v, w, self.scale, self.noise, z_v, z_w)


class _LeaderInputs:
    """A leader's inputs at every tick (the same in every run): its profile, braking from the
    last good inputs at any tick where the profile is not finite (as the robot does)."""

    def __init__(self, robot: cfg.Robot, offset: float, dt: float, n_ticks: int,
                 limits: cfg.Limits) -> None:
        profile = robot.profile()
        t = np.arange(n_ticks) * dt + offset
        try:
            self.v, self.w = profile.arrays(t)
        except ValueError:  # a profile that fails somewhere: tick by tick, braking there
            self.v, self.w = np.empty(n_ticks), np.empty(n_ticks)
            u = (0.0, 0.0)
            for k, tk in enumerate(t.tolist()):
                try:
                    u = profile(tk)
                except ValueError:
                    u = brake(*u, limits.brake_decel, limits.brake_alpha, dt)
                self.v[k], self.w[k] = u

    def at(self, k: int) -> tuple[float, float]:
        return self.v[k], self.w[k]
