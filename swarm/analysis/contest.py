"""Where a robot's recorded data cannot be trusted: more than one stream under its name.

The recorder keeps every distinct message it is sent under a robot's key
(:class:`swarm.record.admission.Seen`), so an insider publishing beside the real robot leaves
both streams in the recording, and which one came first proves nothing. Physics tells them
apart from a robot: a robot's data is **contested** where

- two different states claim one sequence number (a *conflict*), or
- consecutive states, in stamp order, imply a speed beyond the robot's limits (a *jump*:
  the distance between them less :data:`JUMP`, over the time between their stamps, above
  the top speed of its reference point ``v_max + d * omega_max``; two different poses at one
  stamp jump at any speed).

A robot that restarted is not two senders: its numbers begin again near 0 after a silence of
at least :data:`QUIET` s, from its configured pose if that is known, and rise with the stamps
from there as one robot's do (:func:`restarts`). Each such run of its data is judged on its
own; a second sender beside a live robot interleaves its numbers with the robot's and is no
restart.

Flags closer than :data:`JOIN` s make one interval, from the first flagged state's stamp to
the last one's. Errors over an interval are unknown: the alignment leaves the robot's poses
NaN there (:func:`swarm.analysis.recording.run_trace`), so the metrics of every link it is
part of exclude it and divergence is never declared on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JUMP = 0.01  # m: rounding and clock jitter between one robot's consecutive states
JOIN = 0.5  # s: flags this close are one contested interval
QUIET = 0.1  # s: the silence before a restart (a follower's, swarm.wire.stream.QUIET)
FRESH = 1.0  # s: a restart's first number is within this much of the rate from 0...
SLACK = 2  # ...plus this many (a tick on a slot's boundary)


@dataclass
class Contest:
    """One interval of one robot's recorded states where they are not one robot's (s, m/s)."""

    robot: str
    start: float
    end: float
    conflicts: int  # sequence numbers claimed by different states
    jumps: int  # consecutive states further apart than the robot can move
    top_speed: float  # the largest speed implied by a jump (inf: two poses at one stamp)
    limit: float  # the robot's top speed the jumps were judged against

    def note(self, links: list[str]) -> str:
        """The analysis note for this interval; ``links`` are the links it is part of."""
        what = [f"{n} sequence numbers claimed by different states" for n in [self.conflicts]
                if n] + [f"{n} jumps (up to {_speed(self.top_speed)} against its limit of "
                         f"{self.limit:.3g} m/s)" for n in [self.jumps] if n]
        where = (f"; errors of {', '.join(links)} there are unknown, excluded from the "
                 "metrics") if links else ""
        return (f"{self.robot}'s data is contested over {self.start:.2f}-{self.end:.2f} s: "
                f"{' and '.join(what)}: more than one sender under its name{where}")


def _speed(v: float) -> str:
    return "two poses at one instant" if not np.isfinite(v) else f"{v:.3g} m/s"


def _conflicts(states) -> np.ndarray:
    """Indices of states whose sequence number another, different state also claims."""
    cols = (states.omega, states.v, states.theta, states.y, states.x, states.t, states.seq)
    order = np.lexsort(cols)  # by seq, then by content
    seq = states.seq[order]
    content = np.column_stack([c[order] for c in cols[:-1]])
    same_seq = seq[1:] == seq[:-1]
    differs = same_seq & np.any(content[1:] != content[:-1], axis=1)
    flagged = np.zeros(len(seq), dtype=bool)
    flagged[1:] |= differs
    flagged[:-1] |= differs
    # Every claim of a contested number is flagged, however many copies lie between them.
    contested = np.unique(seq[flagged])
    return order[np.isin(seq, contested)]


def _jumps(states, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (the later state of each pair) and implied speeds of the jumps."""
    order = np.lexsort((states.log_time, states.t))
    t, x, y = states.t[order], states.x[order], states.y[order]
    dist = np.hypot(np.diff(x), np.diff(y))
    span = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(span > 0, np.maximum(dist - JUMP, 0.0) / span, np.inf)
    bad = np.where(span > 0, speed > limit, dist > JUMP)
    return order[1:][bad], speed[bad]


def restarts(states, rate: float, origin: tuple[float, float] | None = None,
             reach: float = 0.0) -> np.ndarray:
    """Stamp-order positions where ``states`` begin again as a restarted robot's.

    A position ``i`` (in stamp order) is a restart when its sequence number is below the last
    one's and at most ``FRESH * rate + SLACK``, it comes at least :data:`QUIET` s of stamps
    after the last state, it lies within ``JUMP + reach`` m of ``origin`` (when given: the
    robot's configured position; ``reach`` how far it can go in ``FRESH`` s), and the numbers
    rise strictly from it to the next restart or the end.
    """
    order = np.lexsort((states.log_time, states.t))
    t, seq = states.t[order], states.seq[order]
    cand = np.flatnonzero((np.diff(seq) < 0) & (np.diff(t) >= QUIET)) + 1
    cand = cand[seq[cand] <= FRESH * rate + SLACK]
    if origin is not None and len(cand):
        x, y = states.x[order][cand], states.y[order][cand]
        cand = cand[np.hypot(x - origin[0], y - origin[1]) <= JUMP + reach]
    kept: list[int] = []
    for k in range(len(cand) - 1, -1, -1):  # from the last: each run ends at the next kept
        end = kept[-1] if kept else len(seq)
        if np.all(np.diff(seq[cand[k]:end]) > 0):
            kept.append(int(cand[k]))
    return np.array(sorted(kept), dtype=np.int64)


def _part(states, rows: np.ndarray):
    """The states at ``rows`` (indices), as an object with the same columns."""
    return type(states)(**{f: getattr(states, f)[rows] for f in (
        "t", "x", "y", "theta", "v", "omega", "seq", "log_time", "publish_time")})


def contests(robot: str, states, limit: float, join: float = JOIN, rate: float = 0.0,
             origin: tuple[float, float] | None = None) -> list[Contest]:
    """The contested intervals of one robot's :class:`~swarm.record.columns.RobotStates`,
    judged against its top speed ``limit`` (m/s), each run between its restarts on its own
    (:func:`restarts`, with the control ``rate`` in Hz and the configured ``origin``; no
    restart is looked for with ``rate`` 0); see the module docstring."""
    if len(states.t) < 2:
        return []
    cuts = restarts(states, rate, origin, limit * FRESH) if rate > 0 else np.array([], int)
    if len(cuts):
        order = np.lexsort((states.log_time, states.t))
        parts = [_part(states, order[a:b]) for a, b in
                 zip(np.r_[0, cuts], np.r_[cuts, len(order)], strict=True)]
        found = [c for part in parts for c in contests(robot, part, limit, join)]
        return sorted(found, key=lambda c: c.start)
    conflict = _conflicts(states)
    jump, speeds = _jumps(states, limit)
    if not len(conflict) and not len(jump):
        return []
    stamps = np.concatenate([states.t[conflict], states.t[jump]])
    kind = np.concatenate([np.zeros(len(conflict), dtype=np.int8),
                           np.ones(len(jump), dtype=np.int8)])
    seqs = np.concatenate([states.seq[conflict], np.full(len(jump), -1)])
    speed = np.concatenate([np.zeros(len(conflict)), speeds])
    order = np.argsort(stamps, kind="stable")
    stamps, kind, seqs, speed = stamps[order], kind[order], seqs[order], speed[order]
    cuts = np.flatnonzero(np.diff(stamps) > join) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(stamps)], strict=True):
        k, s = kind[a:b], seqs[a:b]
        n_jumps = int(np.count_nonzero(k == 1))
        out.append(Contest(robot, float(stamps[a]), float(stamps[b - 1]),
                           int(len(np.unique(s[k == 0]))), n_jumps,
                           float(np.max(speed[a:b][k == 1])) if n_jumps else 0.0, limit))
    return out


def top_speed(bounds, robot: str, d: float) -> float:
    """The top speed (m/s) of ``robot``'s reference point under ``bounds``
    (:class:`swarm.wire.bounds.Bounds`: its limits, or a leader's profile)."""
    v_max, w_max = bounds.speeds.get(robot, (np.inf, np.inf))
    return float(v_max + d * w_max)
