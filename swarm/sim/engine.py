"""The in-process, deterministic simulator.

Every robot is stepped with the exact zero-order-hold kinematics at the config's control
rate, and ticks when a robot process would: at ``k * dt + offset``, its phase in the follow
graph (:func:`swarm.agent.phase.tick_offsets`; a follower a phase step after its leaders). So
within period ``k`` the robots are visited in phase order (leaders first among equal phases)
and each robot's period is integrated in two parts with its inputs held: from ``k * dt`` to its
tick with the previous inputs, then to ``(k + 1) * dt`` with the new ones. At its tick each
robot runs the same role code as a robot process (:mod:`swarm.agent.role`) on its true pose of
that moment: a leader evaluates its profile; its state, stamped with its tick time (its pose
then), goes into the inbox each follower keeps for it, which applies the follower's
``[robots.link]`` (latency, jitter, loss) on simulated time; a follower takes the newest
delivered data (on an ideal link, its leader's state of this period, a phase step old; of the
previous period where its offset wrapped), predicts it forward to its tick and calls its brain.
With every offset zero this is the lockstep limit (each follower sees its leaders' state of the
same instant), bit for bit the engine before phases.

The formation errors of the metrics are taken from all robots' true poses at the grid times
``k * dt`` (the common grid a recording's analysis aligns robots to); an estimate is compared
with the truth at its own follower's tick. Noise comes from one generator per robot (sensor)
and one per directed link, seeded from the config seed and the robots' indices, so a run is
repeatable and adding a robot leaves the others' noise unchanged. A robot with a
``[robots.plant]`` moves with its commanded inputs scaled and perturbed
(:mod:`swarm.model.plant`, its own noise stream), while every message carries what it
commanded.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from swarm import config as cfg
from swarm.agent.phase import tick_offsets
from swarm.agent.role import FollowerRole, LeaderRole, telemetry
from swarm.model import formation
from swarm.model.plant import actual_inputs
from swarm.model.profile import Tabulated
from swarm.model.unicycle import Pose, step
from swarm.rundata.trace import LinkTrace, Trace
from swarm.sim.streams import plant_seed
from swarm.wire.messages import State, Telemetry

__all__ = ["simulate"]


def simulate(
    config: cfg.Config, progress: Callable[[float], None] | None = None,
    sink: Callable[[State | Telemetry], None] | None = None,
) -> Trace:
    """Run ``config`` for its duration and return the trace.

    The run stops early, with ``diverged`` set, at the first tick where an error is not finite
    or a distance error exceeds ten times its target (docs/design.md section 5).

    Parameters
    ----------
    config : Config
        The formation.
    progress : callable, optional
        Called now and then with the fraction of the run done.
    sink : callable, optional
        Called with every robot's :class:`State` and every follower's :class:`Telemetry` of
        every tick, the messages a distributed run publishes (for recording).
    """
    dt, d = config.dt, config.d
    order = [config.robot(rid) for rid in config.topological_order()]
    offsets = tick_offsets(config)
    phased = sorted(order, key=lambda r: offsets[r.id])  # stable: leaders first among equals
    clock = _SimClock()
    n_ticks = int(round(config.duration * config.rate)) + 1

    def leader(r: cfg.Robot) -> LeaderRole:  # its profile at its tick times, ahead
        times = [k * dt + offsets[r.id] for k in range(n_ticks)]  # as the loop computes them
        return LeaderRole(r, dt, Tabulated(r.profile(), times))

    roles = {r.id: leader(r) if r.leader is not None else FollowerRole(config, r, clock)
             for r in order}
    # Each leader's state goes into the inbox its followers keep for it (latency, jitter and
    # loss applied there, on simulated time).
    outlets: dict[str, list] = {r.id: [] for r in order}
    for role in roles.values():
        for box in getattr(role, "inboxes", []):
            outlets[box.leader].append(box)
    # Each robot's motion since its last event: (pose, phase in the period (s), inputs held).
    held = {r.id: (Pose(*r.pose), 0.0, (0.0, 0.0)) for r in order}
    ids = [r.id for r in config.robots]
    bodies = {r.id: _Body(r.plant, config.seed, ids.index(r.id)) for r in order
              if r.plant is not None}

    def pose_at(rid: str, phase: float) -> Pose:
        """True pose of ``rid`` at ``phase`` (s) into the current period."""
        pose, since, u = held[rid]
        return pose if phase == since else step(pose, *u, phase - since, d)

    followers = [r for r in order if r.follow is not None]
    # Per-tick records as Python lists (far cheaper to append than numpy element writes).
    pose_log: dict[str, list] = {r.id: [] for r in order}
    input_log: dict[str, list] = {r.id: [] for r in order}
    err_log: dict[str, list] = {r.id: [] for r in followers}
    est_log: dict[str, list] = {r.id: [] for r in followers}
    sat_log: dict[str, list] = {r.id: [] for r in followers}
    status_log: dict[str, list[str]] = {r.id: [] for r in followers}
    relations = {r.id: r.relation for r in followers}
    has_est = {r.id: isinstance(r.observer, (cfg.Luenberger, cfg.EKF)) for r in followers}
    nan2 = (math.nan, math.nan)
    diverged = False
    every = max(1, n_ticks // 100)
    for k in range(n_ticks):
        t0 = k * dt
        if k:  # every robot to the period's start, with the inputs of its last tick
            for r in order:
                pose, since, u = held[r.id]
                held[r.id] = step(pose, *u, dt - since, d), 0.0, u
        poses = {r.id: held[r.id][0] for r in order}  # true poses at t0
        for r in order:
            pose_log[r.id].append(poses[r.id])
        for r in phased:
            rid, phase = r.id, offsets[r.id]
            pose = pose_at(rid, phase)
            t = clock.t = t0 + phase
            decision = roles[rid].tick(t, pose)
            held[rid] = pose, phase, bodies[rid](decision.u) if rid in bodies else decision.u
            input_log[rid].append(decision.u)
            if outlets[rid] or sink is not None:
                msg = State(config.name, rid, k, t, *pose, *decision.u)
                for box in outlets[rid]:
                    box.offer_state(msg, t)
                if sink is not None:
                    sink(msg)
            if sink is not None:
                sink(telemetry(config.name, rid, k, t, decision, getattr(roles[rid], "inboxes", []),
                               config.rate, 0, roles[rid].faults))
            if r.follow is None:
                continue
            cmd = decision.command
            rel = relations[rid]
            q = formation.measure(rel, poses[rid], [poses[lid] for lid in rel.leaders])
            e = formation.errors(rel, q)
            err_log[rid].append(e)
            est = None if cmd is None else cmd.estimate
            if est is not None:
                q = q if phase == 0.0 else formation.measure(
                    rel, pose, [pose_at(lid, phase) for lid in rel.leaders])
            est_log[rid].append(formation.difference(rel, est, q) if est is not None else nan2)
            sat_log[rid].append(cmd is not None and cmd.saturated)
            status_log[rid].append(decision.status)
            diverged = diverged or formation.is_diverged(rel, e)
        if diverged:
            break
        if progress is not None and k % every == 0:
            progress(k / (n_ticks - 1) if n_ticks > 1 else 1.0)
    n = len(pose_log[order[0].id])
    links = [
        LinkTrace(
            r.id,
            config.leaders_of(r),
            relations[r.id].scheme,
            np.array(err_log[r.id], dtype=float).reshape(n, 2),
            np.array(est_log[r.id], dtype=float).reshape(n, 2) if has_est[r.id] else None,
            np.array(sat_log[r.id], dtype=bool),
            status_log[r.id],
        )
        for r in config.followers()
    ]
    if progress is not None:
        progress(1.0)
    return Trace(
        config.name,
        config.duration,
        d,
        np.arange(n) * dt,
        {rid: np.array(a, dtype=float).reshape(n, 3) for rid, a in pose_log.items()},
        {rid: np.array(a, dtype=float).reshape(n, 2) for rid, a in input_log.items()},
        links,
        {rid: rel.target for rid, rel in relations.items()},
        diverged,
    )


class _Body:
    """A robot's plant (:class:`swarm.config.Plant`): the inputs its body really applies."""

    def __init__(self, plant: cfg.Plant, seed: int, index: int) -> None:
        self.plant = plant
        self.noisy = plant.noise[0] > 0 or plant.noise[1] > 0
        self.rng = np.random.default_rng(plant_seed(seed, index))

    def __call__(self, u: tuple[float, float]) -> tuple[float, float]:
        z_v = float(self.rng.standard_normal()) if self.noisy else 0.0
        z_w = float(self.rng.standard_normal()) if self.noisy else 0.0
        return actual_inputs(u[0], u[1], self.plant.scale, self.plant.noise, z_v, z_w)


class _SimClock:
    """Simulated run time, read by the inboxes when they stamp arrivals."""

    t = 0.0

    def now(self) -> float:
        return self.t
