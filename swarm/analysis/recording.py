"""Metrics and plots from a recording: the true states of every robot, aligned in time.

Each robot stamps its state at its own loop's ticks. To compare a follower with its leaders
at matching times, every robot's recorded state is carried to a common grid ``t_k = k / rate``
by the exact kinematics: between its ticks a robot holds its inputs (zero-order hold), so
stepping its latest state at or before ``t_k`` forward by ``t_k - t_s`` with
:func:`swarm.model.unicycle.step` gives its true pose at ``t_k``. A robot's data counts as
missing (NaN) before its first state and once it has sent nothing for ``gap`` seconds (a
robot that died or froze), and over the intervals where its data is contested (more than
one sender under its name: :mod:`swarm.analysis.contest`), where its true pose is unknown. The
result is a :class:`~swarm.rundata.trace.Trace`, as a simulator's run is, so the metrics
document and the plots come from the same code as for ``swarm sim``.
"""

from __future__ import annotations

import math

import numpy as np

from swarm import config as cfg
from swarm.model import formation
from swarm.model.unicycle import Pose, step
from swarm.rundata.trace import LinkTrace, Trace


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


def _estimate_errors(robot: cfg.Robot, run, d: float, gap: float, grid: np.ndarray):
    """Estimate minus truth of ``(l, phi)`` at the follower's telemetry stamps, held on grid."""
    tel, rel = run.telemetry.get(robot.id), robot.relation
    if tel is None or rel.scheme != "l-phi":
        return None
    has = ~np.isnan(tel.estimate[:, 0])  # NaN marks a message without an estimate
    leader = run.states.get(rel.leaders[0])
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
        q = formation.measure(rel, Pose(*fp[i]), [Pose(*lp[i])])
        errs[i] = formation.difference(rel, (float(est[i, 0]), float(est[i, 1])), q)
    idx = _hold_index(stamps, grid)
    out = np.full((len(grid), 2), np.nan)
    ok = idx >= 0
    out[ok] = errs[idx[ok]]
    return out


def _unknown(grid: np.ndarray, spans, dt: float, gap: float) -> np.ndarray:
    """Mask of grid times whose held state may come from a contested interval ``(a, b)``."""
    out = np.zeros(len(grid), dtype=bool)
    for a, b in spans:
        out |= (grid >= a - dt) & (grid <= b + gap)  # a state of the interval is held <= gap
    return out


def run_trace(run, config: cfg.Config, gap: float | None = None,
              contested: dict[str, list[tuple[float, float]]] | None = None) -> Trace:
    """The :class:`Trace` of a recorded run on the grid ``k / rate`` (see module docstring).

    ``contested``: per robot, the intervals ``(start, end)`` (s) where its data is contested.
    """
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
    unknown = {rid: _unknown(grid, spans, dt, gap) for rid, spans in (contested or {}).items()
               if rid in poses}
    for rid, mask in unknown.items():
        poses[rid][mask] = np.nan
        inputs[rid][mask] = np.nan
    links, targets, diverged = [], {}, False
    for r in config.followers():
        rel = r.relation
        errors = formation.error_series(rel, poses[r.id], [poses[lid] for lid in rel.leaders])
        targets[r.id] = rel.target
        # Missing data (NaN rows) is not divergence here; the metrics mark such links unsettled.
        ok = np.all(np.isfinite(errors), axis=1)
        diverged |= formation.is_diverged(rel, errors[ok])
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
        est = _estimate_errors(r, run, d, gap, grid)
        if est is not None:
            for rid in (r.id, *rel.leaders):
                if rid in unknown:
                    est[unknown[rid]] = np.nan
        links.append(LinkTrace(r.id, config.leaders_of(r), rel.scheme, errors, est, sat,
                               status))
    return Trace(config.name, config.duration, d, grid, poses, inputs, links, targets, diverged)
