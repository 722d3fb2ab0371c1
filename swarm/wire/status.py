"""A robot's status at one tick: the one place that builds and reads the status strings.

Telemetry carries the status as a string: ``"ok"`` or a control-law status such as
``"near-singular"`` (the law ran), ``"waiting"`` (no leader data yet), ``"stale:<id>"``,
``"lost:<id>"`` or ``"contested:<id>"`` (the data of leader ``<id>`` is too old, its
liveliness token went away, or two senders claim its name), or ``"fault"`` (the tick failed).
In all but the first case the robot brakes.
"""

from __future__ import annotations

OK = "ok"
WAITING = "waiting"
FAULT = "fault"
STALE = "stale"
LOST = "lost"
CONTESTED = "contested"
LEADER_TROUBLE = (STALE, LOST, CONTESTED)  # kinds that name the leader concerned


def for_leader(kind: str, leader: str) -> str:
    """The status string of ``kind`` (one of :data:`LEADER_TROUBLE`) about ``leader``."""
    if kind not in LEADER_TROUBLE:
        raise ValueError(f"{kind!r} is not a leader status ({', '.join(LEADER_TROUBLE)})")
    return f"{kind}:{leader}"


def parse(status: str) -> tuple[str, str | None]:
    """``(kind, leader id or None)`` of a status string."""
    kind, _, leader = status.partition(":")
    return kind, leader or None


def brakes(status: str) -> bool:
    """Whether a robot with this status brakes at that tick (it has no usable leader data,
    or its tick failed)."""
    kind = parse(status)[0]
    return kind in LEADER_TROUBLE or kind in (WAITING, FAULT)


def is_episode(status: str) -> bool:
    """Whether this status belongs to a braking *episode*: braking after leader data had
    arrived (``waiting`` at the start of a run is not one)."""
    return brakes(status) and parse(status)[0] != WAITING
