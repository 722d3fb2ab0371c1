"""Compact per-robot columns of a recording, built as it streams.

States and telemetry are appended to growable typed buffers (``array.array``, 8 bytes a value)
as messages are decoded, and become numpy arrays, sorted by log time, when reading ends. So a
recording's memory is that of the arrays the analysis uses, not of its messages as objects.
Telemetry keeps what the analysis (and the tests of a run) use: times, sequence, status and
the leader it concerns (both categorical), saturation, errors, estimate, commanded and applied
inputs, loop rate, missed, late and failed ticks, the observer's innovation and NIS and, per
leader link, its counters, age, latency and sequence. :class:`TelemetryLog`
still reads like the list of message dicts it replaces.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.record.decode import RState, RTelemetry
from swarm.wire.status import from_recorded

NAN2 = (math.nan, math.nan)
MAX_STATUSES = 4096  # distinct statuses and leaders per robot (a hostile file could invent more)


@dataclass
class RobotStates:
    """One robot's recorded states, in log-time order (floats in s, m, rad; times in ns)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    seq: np.ndarray
    log_time: np.ndarray
    publish_time: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class LinkLog:
    """One leader's link statistics as a follower reported them (swarm.wire.messages.LinkStats).

    ``rows``: indices into the follower's :class:`TelemetryLog` of the messages that carried
    this link (ascending); the other arrays are aligned with ``rows``. ``age`` and its parts
    ``latency``, ``queueing``, ``phase`` (s) are NaN and ``seq`` is -1 where the message had
    ``None`` (``queueing`` and ``phase`` in telemetry from before they existed);
    ``probations`` and ``resumed`` are the follower's counts (0 where older telemetry had
    none).
    """

    rows: np.ndarray
    received: np.ndarray
    rejected: np.ndarray
    dropped: np.ndarray
    delivered: np.ndarray
    age: np.ndarray
    latency: np.ndarray
    seq: np.ndarray
    queueing: np.ndarray
    phase: np.ndarray
    probations: np.ndarray
    resumed: np.ndarray

    def entry(self, k: int) -> dict[str, Any]:
        """The ``k``-th entry as the LinkStats dict it was recorded as."""
        def opt(x: float) -> float | None:
            return None if math.isnan(x) else float(x)

        return {"received": int(self.received[k]), "rejected": int(self.rejected[k]),
                "dropped": int(self.dropped[k]), "delivered": int(self.delivered[k]),
                "age": opt(self.age[k]), "latency": opt(self.latency[k]),
                "seq": None if self.seq[k] < 0 else int(self.seq[k]),
                "queueing": opt(self.queueing[k]), "phase": opt(self.phase[k]),
                "probations": int(self.probations[k]), "resumed": int(self.resumed[k])}


@dataclass
class TelemetryLog:
    """One follower's telemetry, in log-time order.

    ``t`` (s), ``seq``, ``log_time`` (ns), ``status`` (codes into ``statuses``: the
    :class:`swarm.wire.status.Status` values, as recorded), ``leader`` (codes into ``leaders``,
    -1 where the status names none), ``saturated``,
    ``errors``, ``estimate``, ``command`` and ``applied`` (N x 2, m/s and rad/s for the inputs;
    NaN rows where the message had ``None``), ``loop_hz`` (Hz), ``missed``, ``faults``, ``late``
    (cumulative counts), ``innovation`` (m) and ``nis`` (NaN where the message had ``None``);
    ``links[leader]``: a :class:`LinkLog`. Indexing and iteration give the
    messages as dicts of these fields (for tests and scripts; the analysis uses the arrays).
    """

    robot: str
    t: np.ndarray
    seq: np.ndarray
    log_time: np.ndarray
    status: np.ndarray
    statuses: list[str]
    saturated: np.ndarray
    errors: np.ndarray
    estimate: np.ndarray
    command: np.ndarray
    applied: np.ndarray
    loop_hz: np.ndarray
    missed: np.ndarray
    faults: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    leader: np.ndarray
    leaders: list[str]
    late: np.ndarray
    links: dict[str, LinkLog] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, i: int) -> dict[str, Any]:
        i = range(len(self))[i]  # negative indices; IndexError past the end

        def pair(a: np.ndarray) -> list[float] | None:
            return None if math.isnan(a[i, 0]) else [float(a[i, 0]), float(a[i, 1])]

        def opt(a: np.ndarray) -> float | None:
            return None if math.isnan(a[i]) else float(a[i])

        links = {}
        for lid, log in self.links.items():
            k = int(np.searchsorted(log.rows, i))
            if k < len(log.rows) and log.rows[k] == i:
                links[lid] = log.entry(k)
        leader = int(self.leader[i])
        return {"robot": self.robot, "seq": int(self.seq[i]), "t": float(self.t[i]),
                "status": self.statuses[self.status[i]],
                "leader": self.leaders[leader] if leader >= 0 else None,
                "errors": pair(self.errors),
                "estimate": pair(self.estimate), "command": pair(self.command),
                "applied": pair(self.applied), "saturated": bool(self.saturated[i]),
                "links": links, "loop_hz": float(self.loop_hz[i]), "missed": int(self.missed[i]),
                "faults": int(self.faults[i]), "late": int(self.late[i]),
                "innovation": opt(self.innovation), "nis": opt(self.nis)}

    def __iter__(self):
        return (self[i] for i in range(len(self)))


class StateBuffer:
    """Growable columns of one robot's states."""

    def __init__(self) -> None:
        self.floats = array("d")  # t, x, y, theta, v, omega per state
        self.ints = array("q")  # seq, log time, publish time per state

    def add(self, s: RState, log_time: int, publish_time: int) -> None:
        """Append one decoded state (times in ns, below 2^63)."""
        self.floats.extend((s.t, s.x, s.y, s.theta, s.v, s.omega))
        self.ints.extend((s.seq, log_time, publish_time))

    def finish(self) -> RobotStates:
        """The columns as arrays sorted by log time (stable: file order among equal times)."""
        fl = np.frombuffer(self.floats, dtype=np.float64).reshape(-1, 6)
        ints = np.frombuffer(self.ints, dtype=np.int64).reshape(-1, 3)
        order = np.argsort(ints[:, 1], kind="stable")
        return RobotStates(*_columns(fl, order), *_columns(ints, order))


def _columns(table: np.ndarray, order: np.ndarray) -> list[np.ndarray]:
    """Each column of ``table`` in ``order``, contiguous (one copy per column)."""
    return [table[:, k].take(order) for k in range(table.shape[1])]


class _LinkBuffer:
    def __init__(self) -> None:
        # row, received, rejected, dropped, delivered, seq, probations, resumed
        self.ints = array("q")
        self.floats = array("d")  # age, latency, queueing, phase


class TelemetryBuffer:
    """Growable columns of one follower's telemetry."""

    def __init__(self, robot: str) -> None:
        self.robot = robot
        # t, errors, estimate, command, applied (2 each), loop_hz, innovation, nis
        self.floats = array("d")
        # seq, log time, status code, leader code, saturated, missed, faults, late
        self.ints = array("q")
        self.codes: dict[str, int] = {}
        self.leader_codes: dict[str, int] = {}
        self.links: dict[str, _LinkBuffer] = {}

    def add(self, m: RTelemetry, log_time: int) -> bool:
        """Append one decoded message (log time in ns); False if refused (too many statuses
        or leaders)."""
        status, leader = from_recorded(m.status, m.leader)
        code = _code(self.codes, status)
        who = -1 if leader is None else _code(self.leader_codes, leader)
        if code is None or who is None:
            return False
        row = len(self.ints) // 8
        self.floats.extend((m.t, *(m.errors or NAN2), *(m.estimate or NAN2),
                            *(m.command or NAN2), *(m.applied or NAN2), m.loop_hz,
                            math.nan if m.innovation is None else m.innovation,
                            math.nan if m.nis is None else m.nis))
        self.ints.extend((m.seq, log_time, code, who, m.saturated, m.missed, m.faults, m.late))
        for lid, s in m.links.items():
            buf = self.links.get(lid)
            if buf is None:
                buf = self.links[lid] = _LinkBuffer()
            buf.ints.extend((row, s.received, s.rejected, s.dropped, s.delivered,
                             -1 if s.seq is None else s.seq, s.probations, s.resumed))
            buf.floats.extend(math.nan if x is None else x
                              for x in (s.age, s.latency, s.queueing, s.phase))
        return True

    def finish(self) -> TelemetryLog:
        """The columns as arrays sorted by log time (stable)."""
        fl = np.frombuffer(self.floats, dtype=np.float64).reshape(-1, 12)
        ints = np.frombuffer(self.ints, dtype=np.int64).reshape(-1, 8)
        order = np.argsort(ints[:, 1], kind="stable")
        where = np.empty_like(order)
        where[order] = np.arange(len(order))  # old row -> new row
        links = {}
        for lid, buf in self.links.items():
            li = np.frombuffer(buf.ints, dtype=np.int64).reshape(-1, 8)
            lf = np.frombuffer(buf.floats, dtype=np.float64).reshape(-1, 4)
            rows = where[li[:, 0]]
            o = np.argsort(rows, kind="stable")
            li_cols = _columns(li, o)
            age, latency, queueing, phase = _columns(lf, o)
            links[lid] = LinkLog(rows[o], *li_cols[1:5], age, latency, li_cols[5], queueing,
                                 phase, li_cols[6], li_cols[7])
        t, *pairs, loop_hz, innovation, nis = _columns(fl, order)
        seq, log_time, status, leader, saturated, missed, faults, late = _columns(ints, order)
        return TelemetryLog(
            self.robot, t, seq, log_time, status.astype(np.int32), list(self.codes),
            saturated.astype(bool), *(np.column_stack(pairs[k:k + 2]) for k in range(0, 8, 2)),
            loop_hz, missed, faults, innovation, nis, leader.astype(np.int32),
            list(self.leader_codes), late, links)


def _code(codes: dict[str, int], value: str) -> int | None:
    """``value``'s code in ``codes`` (a new one if need be), or None when ``codes`` is full."""
    code = codes.get(value)
    if code is None and len(codes) < MAX_STATUSES:
        code = codes[value] = len(codes)
    return code
