"""Metrics and plots from a recording: the true states of every robot, aligned in time.

Each robot stamps its state at its own loop's ticks. To compare a follower with its leaders
at matching times, every robot's recorded state is carried to a common grid ``t_k = k / rate``
by the exact kinematics: between its ticks a robot holds its inputs (zero-order hold), so
stepping its latest state at or before ``t_k`` forward by ``t_k - t_s`` with
:func:`swarm.model.unicycle.step` gives its true pose at ``t_k``. A robot's data counts as
missing (NaN) before its first state and once it has sent nothing for ``gap`` seconds (a
robot that died or froze). The result is the simulator's :class:`~swarm.sim.engine.Trace`,
so the metrics document and the plots come from the same code as for ``swarm sim``.
"""

from __future__ import annotations

import math

import numpy as np

from swarm import config as cfg
from swarm.model.angles import wrap
from swarm.model.geometry import l_phi
from swarm.model.unicycle import Pose, step
from swarm.sim.engine import LinkTrace, Trace
from swarm.sim.metrics import is_diverged


def _hold_index(stamps: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Index of the latest stamp at or before each grid time (-1 if none)."""
    return np.searchsorted(stamps, grid + 1e-9, side="right") - 1


def resample_states(states, grid: np.ndarray, d: float, gap: float) -> tuple[np.ndarray, ...]:
    """Poses (K, 3) and inputs (K, 2) of one robot on ``grid`` (s), NaN where data is missing.

    ``states`` has arrays ``t, x, y, theta, v, omega`` sorted by ``t``.
    """
    k = len(grid)
    poses = np.full((k, 3), np.nan)
    inputs = np.full((k, 2), np.nan)
    if len(states.t) == 0:
        return poses, inputs
    idx = _hold_index(states.t, grid)
    for i, j in enumerate(idx):
        if j < 0:
            continue
        age = grid[i] - states.t[j]
        if age > gap:
            continue
        v, w = states.v[j], states.omega[j]
        poses[i] = step(Pose(states.x[j], states.y[j], states.theta[j]), v, w, age, d)
        inputs[i] = (v, w)
    return poses, inputs


def _link_errors(robot: cfg.Robot, poses: dict[str, np.ndarray]) -> np.ndarray:
    f = robot.follow
    own = poses[robot.id]
    out = np.full((len(own), 2), np.nan)
    for i in range(len(own)):
        if isinstance(f, cfg.LPhi):
            lead = poses[f.leader][i]
            if np.isnan(lead[0]) or np.isnan(own[i, 0]):
                continue
            l, phi = l_phi(Pose(*lead), Pose(*own[i]))
            out[i] = (l - f.l, wrap(phi - f.phi))
        else:
            a, b = poses[f.leaders[0]][i], poses[f.leaders[1]][i]
            if np.isnan(a[0]) or np.isnan(b[0]) or np.isnan(own[i, 0]):
                continue
            la, _ = l_phi(Pose(*a), Pose(*own[i]))
            lb, _ = l_phi(Pose(*b), Pose(*own[i]))
            out[i] = (la - f.l[0], lb - f.l[1])
    return out


def _estimate_errors(robot: cfg.Robot, run, d: float, gap: float, grid: np.ndarray):
    """Estimate minus truth of ``(l, phi)`` at the follower's telemetry stamps, held on grid."""
    tel = run.telemetry.get(robot.id)
    if tel is None or not isinstance(robot.follow, cfg.LPhi):
        return None
    has = ~np.isnan(tel.estimate[:, 0])  # NaN marks a message without an estimate
    leader = run.states.get(robot.follow.leader)
    if not has.any() or leader is None:
        return None
    own = run.states[robot.id]
    stamps, est = tel.t[has], tel.estimate[has]
    errs = np.full((len(stamps), 2), np.nan)
    lp, _ = resample_states(leader, stamps, d, gap)
    fp, _ = resample_states(own, stamps, d, gap)
    for i in range(len(stamps)):
        if np.isnan(lp[i, 0]) or np.isnan(fp[i, 0]):
            continue
        l, phi = l_phi(Pose(*lp[i]), Pose(*fp[i]))
        errs[i] = (float(est[i, 0]) - l, wrap(float(est[i, 1]) - phi))
    idx = _hold_index(stamps, grid)
    out = np.full((len(grid), 2), np.nan)
    ok = idx >= 0
    out[ok] = errs[idx[ok]]
    return out


def run_trace(run, config: cfg.Config, gap: float | None = None) -> Trace:
    """The :class:`Trace` of a recorded run on the grid ``k / rate`` (see module docstring)."""
    d, dt = config.d, config.dt
    gap = max(3 * dt, 0.25) if gap is None else gap
    ends = [s.t[-1] for s in run.states.values() if len(s.t)]
    t_end = min(max(ends), config.duration) if ends else 0.0
    grid = np.arange(int(math.floor(t_end / dt + 1e-9)) + 1) * dt
    poses, inputs = {}, {}
    for r in config.robots:
        states = run.states.get(r.id)
        if states is None:
            poses[r.id] = np.full((len(grid), 3), np.nan)
            inputs[r.id] = np.full((len(grid), 2), np.nan)
        else:
            poses[r.id], inputs[r.id] = resample_states(states, grid, d, gap)
    links, targets, diverged = [], {}, False
    for r in config.followers():
        f = r.follow
        errors = _link_errors(r, poses)
        scheme = "l-phi" if isinstance(f, cfg.LPhi) else "l-l"
        targets[r.id] = (f.l, f.phi) if scheme == "l-phi" else (f.l[0], f.l[1])
        # Missing data (NaN rows) is not divergence here; the metrics mark such links unsettled.
        ok = np.all(np.isfinite(errors), axis=1)
        diverged |= is_diverged(errors[ok], scheme, targets[r.id])
        tel = run.telemetry.get(r.id)
        sat = np.zeros(len(grid), dtype=bool)
        status = ["none"] * len(grid)
        if tel is not None and len(tel):
            # The follower's latest telemetry at or before each grid time (none before it).
            idx = _hold_index(tel.t, grid)
            ok = idx >= 0
            sat[ok] = tel.saturated[idx[ok]]
            names = np.array([*tel.statuses, "none"], dtype=object)
            status = names[np.where(ok, tel.status[idx], len(tel.statuses))].tolist()
        links.append(LinkTrace(r.id, config.leaders_of(r), scheme, errors,
                               _estimate_errors(r, run, d, gap, grid), sat, status))
    return Trace(config.name, config.duration, d, grid, poses, inputs, links, targets, diverged)
