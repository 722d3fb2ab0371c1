"""The batch simulator: many independent runs of one formation, advanced together as arrays.

Every quantity of a robot (pose, inputs, its brain's state) is an array over the runs of the
batch; the laws, observers, saturation, braking, prediction and kinematics are the kernels the
robot processes run (:mod:`swarm.model.xp`: numpy here, floats there), and the links apply the
robots' impairment rules and random streams (:mod:`swarm.sim.links`). ``swarm sim`` is this
engine with one run, sweeps and studies run it with many; a run gives the same result alone
and in any batch.

Time, as in a distributed run: robot ``i`` ticks at ``k dt + o_i`` (its phase in the follow
graph, :func:`swarm.agent.phase.tick_offsets`). Within period ``k`` the robots are visited in
phase order (leaders first among equal phases); each robot's period is integrated in two parts
with its inputs held, from ``k dt`` to its tick with the previous inputs and from there to
``(k + 1) dt`` with the new ones. At its tick a leader takes its profile's inputs; a follower
takes the newest delivered sample of each leader, brakes if it has none (``waiting``) or it is
older than ``stale_after`` (``stale``), else predicts it forward (``predict = true``),
measures, estimates, applies its law and saturates. Its state goes into its history for its
own followers.

The formation errors of the metrics are taken from the true poses at ``k dt``, an estimate is
compared with the truth at its follower's tick, and a run stops counting (``diverged``) after
the first tick where an error is not finite or a distance error exceeds ten times its target
(DESIGN.md section 5). :func:`swarm.sim.engine.simulate` runs the robots' own role objects on
simulated time instead, one run at a time: the reference this engine is held equal to, and the
engine that feeds recordings.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from swarm import config as cfg
from swarm.agent.follower import LeaderView
from swarm.agent.phase import tick_offsets
from swarm.control.saturation import brake
from swarm.estimation.prediction import predict_pose
from swarm.model.plant import actual_inputs
from swarm.model.unicycle import Pose, advance
from swarm.sim import runs
from swarm.sim.batchlogs import OK, STALE, WAITING, Logs, codes
from swarm.sim.engine import simulate
from swarm.sim.links import Feed, History
from swarm.sim.metrics import trace_document
from swarm.sim.streams import NormalStreams, plant_seed


@dataclass
class _Robot:
    """One robot of the batch: its row in the batch's stacked state, and its history."""

    cfg: cfg.Robot
    row: int
    offset: float
    history: History | None = None


def simulate_batch(configs: Sequence[cfg.Config], trace: bool = False,
                   progress: Callable[[float], None] | None = None) -> list:
    """Run configs of one structure (:func:`swarm.sim.runs.structure`) together.

    Parameters
    ----------
    configs : sequence of Config
        The runs, all of one structure.
    trace : bool
        Return each run's :class:`~swarm.sim.engine.Trace` (poses, inputs, errors, statuses
        per tick) instead of its metrics document; costs memory in proportion to runs times
        ticks times robots.
    progress : callable, optional
        Called now and then with the fraction of the run done.

    Returns
    -------
    list
        One metrics document (DESIGN.md section 5) or Trace per config, in order.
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
    one on the reference engine. Measured (process time per run, batch over reference): Exp 2
    1.9 at 1 run, 0.96 at 2, 0.48 at 4; triangle_strip(10) 3.8, 1.9, 0.97 at 1, 2, 4; any
    EKF 0.2 at 1 run (filterpy is slow); the LQR 1.6 at 4 runs, 0.84 at 8 (Exp 2, 5 s)."""
    followers = config.followers()
    if any(isinstance(r.observer, cfg.EKF) for r in followers):
        return True
    lqr = any(isinstance(runs.controller(r), cfg.LQR) for r in followers)
    return n_runs >= (8 if lqr else 4)


def documents(configs: Sequence[cfg.Config]) -> list[dict]:
    """Metrics documents of any configs, in input order: each structure's runs in batches
    whose per-tick logs stay within :data:`LOG_BUDGET`, or run by run on the reference engine
    where too few share a structure for arrays to pay (:func:`worth_batching`); either gives
    the same document to rounding."""
    out: list = [None] * len(configs)
    for members in runs.group(configs):
        c0 = configs[members[0]]
        if not worth_batching(c0, len(members)):
            for j in members:
                out[j] = trace_document(simulate(configs[j]))
            continue
        logs = sum(1 + (r.observer is not None and not isinstance(r.observer, cfg.NoObserver))
                   for r in c0.followers())
        per_run = 16 * logs * (int(round(c0.duration * c0.rate)) + 1)
        size = max(1, LOG_BUDGET // max(1, per_run))
        for i in range(0, len(members), size):
            part = members[i:i + size]
            for j, doc in zip(part, simulate_batch([configs[j] for j in part]), strict=True):
                out[j] = doc
    return out


class _Batch:
    """The runs' state: every robot's pose and inputs stacked, ``(robots, runs)`` each."""

    def __init__(self, configs: list[cfg.Config], trace: bool) -> None:
        c0 = configs[0]
        self.configs, self.trace = configs, trace
        self.n_runs = n = len(configs)
        self.dt, self.d = c0.dt, c0.d
        self.n_ticks = int(round(c0.duration * c0.rate)) + 1
        offsets = tick_offsets(c0)
        order = [c0.robot(rid) for rid in c0.topological_order()]
        self.robots = {r.id: _Robot(r, i, offsets[r.id]) for i, r in enumerate(order)}
        poses = np.array([[c.robot(r.id).pose for c in configs] for r in order], dtype=float)
        self.x, self.y, self.th = (poses[:, :, i].copy() for i in range(3))
        self.v, self.w = np.zeros((len(order), n)), np.zeros((len(order), n))  # commanded
        self.tv, self.tw = np.zeros((len(order), n)), np.zeros((len(order), n))  # moved with
        self.bodies = {r.id: _Body(configs, r.id) for r in order if r.plant is not None}
        self.offsets = np.array([[offsets[r.id]] for r in order])
        self.since = np.zeros((len(order), 1))  # phase (s) of each robot's held pose
        self.phased = sorted(order, key=lambda r: offsets[r.id])  # stable: leaders first
        self.leaders = {r.id: _LeaderInputs(r, offsets[r.id], c0.dt, self.n_ticks,
                                            runs.limits(r)) for r in order if r.leader}
        self.followers = {r.id: _Follower(configs, r, offsets, self.n_ticks)
                          for r in order if r.follow is not None}
        for f in self.followers.values():
            for feed in f.feeds:
                depth = feed.depth(c0.dt, f.stale_after, f.offset)
                src = self.robots[feed.leader]
                if src.history is None or src.history.depth < depth:
                    src.history = History(max(depth, src.history.depth if src.history else 0),
                                          n)

    def pose(self, rid: str) -> Pose:
        """True pose of ``rid`` held now (at the period's start, or at its tick once it ticked)."""
        i = self.robots[rid].row
        return Pose(self.x[i], self.y[i], self.th[i])

    def run(self, progress) -> list:
        n_ticks, dt, n = self.n_ticks, self.dt, self.n_runs
        logs = Logs(self, n_ticks)
        end = np.full(n, n_ticks - 1)
        alive = np.ones(n, dtype=bool)
        every = max(1, n_ticks // 100)
        movers = np.flatnonzero(self.offsets[:, 0] > 0)
        for k in range(n_ticks):
            if k:  # every robot to the period's start, with the inputs of its last tick
                self.x, self.y, self.th = advance(self.x, self.y, self.th, self.tv, self.tw,
                                                  dt - self.since, self.d, np)
                self.since[:] = 0.0
            logs.period(k)
            # Each robot's pose at its tick: its inputs are held until then (robots that tick
            # at the period's start are there already).
            at_tick = [self.x, self.y, self.th]
            if len(movers):
                ahead = advance(self.x[movers], self.y[movers], self.th[movers],
                                self.tv[movers], self.tw[movers], self.offsets[movers], self.d,
                                np)
                at_tick = [_with_rows(b, movers, a) for a, b in zip(ahead, at_tick, strict=True)]
            diverged = np.zeros(n, dtype=bool)
            for r in self.phased:
                rb = self.robots[r.id]
                i = rb.row
                pose = Pose(at_tick[0][i], at_tick[1][i], at_tick[2][i])
                if r.leader is not None:
                    v, w = self.leaders[r.id].at(k)
                else:
                    f = self.followers[r.id]
                    v, w = f.tick(k, k * dt + rb.offset, pose, self, alive, logs)
                    diverged |= logs.diverged(f, k)
                self.x[i], self.y[i], self.th[i] = pose
                self.v[i], self.w[i] = v, w
                self.tv[i], self.tw[i] = self.bodies[r.id](v, w) if r.id in self.bodies else (v, w)
                self.since[i] = rb.offset
                logs.inputs(r.id, k, v, w)
                if rb.history is not None:
                    rb.history.put(k, (*pose, self.v[i], self.w[i]))
            newly = diverged & alive
            end[newly] = k
            alive &= ~newly
            if not alive.any():
                break
            if progress is not None and k % every == 0:
                progress(k / (n_ticks - 1) if n_ticks > 1 else 1.0)
        if progress is not None:
            progress(1.0)
        return logs.results(end, ~alive)

    def pose_at(self, rid: str, phase: float) -> Pose:
        """True pose of ``rid`` at ``phase`` (s) into the current period."""
        i = self.robots[rid].row
        since = float(self.since[i, 0])
        if phase == since:
            return self.pose(rid)
        return Pose(*advance(self.x[i], self.y[i], self.th[i], self.tv[i], self.tw[i],
                             phase - since, self.d, np))


def _with_rows(a: np.ndarray, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """A copy of ``a`` with ``rows`` replaced by ``values``."""
    out = a.copy()
    out[rows] = values
    return out


class _Body:
    """A robot's plant over runs (:class:`swarm.config.Plant`): the inputs its body applies."""

    def __init__(self, configs: list[cfg.Config], rid: str) -> None:
        def col(get):
            return runs.column(configs, rid, lambda r: get(r.plant))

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


class _Follower:
    """One follower over runs: its feeds, its brain (the robots' own, over arrays), braking."""

    def __init__(self, configs: list[cfg.Config], robot: cfg.Robot, offsets: dict[str, float],
                 n_ticks: int) -> None:
        rid, c0 = robot.id, configs[0]
        self.id, self.offset, self.dt, self.d = rid, offsets[rid], c0.dt, c0.d
        self.relation = runs.relation(configs, rid)
        self.scheme = self.relation.scheme
        self.leader_ids = list(robot.leader_ids)
        self.feeds = [Feed(configs, rid, lid, offsets, n_ticks) for lid in self.leader_ids]
        link = runs.link
        self.stale_after = runs.column(configs, rid, lambda r: link(r).stale_after)
        self.stale_min = float(self.stale_after.min())
        self.predict = np.array([link(c.robot(rid)).predict for c in configs])
        self.predict_all = bool(self.predict.all())
        self.decel = runs.column(configs, rid, lambda r: runs.limits(r).brake_decel)
        self.alpha = runs.column(configs, rid, lambda r: runs.limits(r).brake_alpha)
        self.brain = runs.brain(configs, rid)
        self.estimator = getattr(self.brain, "estimator", None)

    def tick(self, k: int, t: float, own: Pose, batch: _Batch, alive: np.ndarray, logs):
        """This tick's inputs in every run (the robot's FollowerRole.tick, over runs).

        The leaders' samples come from the feeds; a run with no sample yet (``waiting``) or a
        stale one brakes, the others run the brain. On ideal links the sample's age is one
        number for all runs, which spares the per-run tests where nothing can be stale.
        """
        n = batch.n_runs
        views, status, trouble, oldest = [], OK, False, -np.inf
        for feed in self.feeds:
            newest = feed.at(k)
            sx, sy, sth, sv, sw = batch.robots[feed.leader].history.get(newest)
            age = t - (newest * self.dt + feed.send_offset)
            waiting = np.asarray(newest < 0)  # an array even on ideal links: ~ must be "not"
            if logs.full:
                oldest = np.maximum(oldest, np.where(waiting, np.nan, age))
            if feed.lag is None or waiting or age > self.stale_min:
                stale = ~waiting & (age > self.stale_after)
                if logs.full:
                    status = np.where(~trouble & waiting, WAITING, status)
                    status = np.where(~trouble & stale, STALE, status)
                trouble = trouble | waiting | stale
            pose = Pose(sx, sy, sth)
            if feed.lag is None or age > 0:  # else the sample is of this very instant
                ahead = predict_pose(pose, sv, sw, age, self.d, np)
                pose = ahead if self.predict_all else Pose(
                    *(np.where(self.predict, a, b) for a, b in zip(ahead, pose, strict=True)))
            views.append(LeaderView(pose, sv, sw))
        ran = alive if trouble is False else ~trouble & alive
        cmd = self.brain.tick(own, views[0] if self.scheme == "l-phi" else tuple(views), ran)
        v, w = cmd.v, cmd.w
        if trouble is not False or not alive.all():
            i = batch.robots[self.id].row
            bv, bw = brake(batch.v[i], batch.w[i], self.decel, self.alpha, self.dt, np)
            v, w = np.where(ran, v, bv), np.where(ran, w, bw)
            if self.estimator is not None:
                self.estimator.applied(v, w)  # what was applied, braking or not
        if logs.full:
            status = np.where(ran, codes(cmd.status), np.broadcast_to(status, (n,)))
            logs.age[self.id][k] = oldest
        logs.follower(self, k, own, batch, ran, cmd.saturated, status, cmd.estimate)
        return v, w
