"""A robot's status at one tick: the kinds it can have and the one rule of which ones brake.

A status is one :class:`Status`; the leader it concerns, for the kinds that name one
(:data:`LEADER_TROUBLE`), travels beside it (:attr:`swarm.wire.messages.Telemetry.leader`).
``ok`` and the control-law statuses (``near-singular``, ``non-finite-command``) mean the law
ran; ``waiting`` (no leader data yet), ``stale``, ``lost``, ``contested``, ``probation`` (the
leader's data is too old or arrived before its token last went away, its token went away,
two senders claim its name, or its stream came back away from where it was predicted and has
not yet shown a robot moving within its limits, :mod:`swarm.wire.stream`) and ``fault`` (the
tick failed) mean the robot brakes (:func:`is_braking`).
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["BRAKING", "CODE", "LEADER_TROUBLE", "STATUSES", "Status", "codes", "from_recorded",
           "is_braking", "is_episode", "label"]


class Status(StrEnum):
    """Every status a robot's tick can have."""

    # A str: Status.OK == "ok", so recorded strings and members compare alike.

    OK = "ok"
    NEAR_SINGULAR = "near-singular"  # swarm.control.ll damps its inverse near collinearity
    NON_FINITE_COMMAND = "non-finite-command"  # the law's inputs are not finite numbers
    WAITING = "waiting"
    STALE = "stale"
    LOST = "lost"
    CONTESTED = "contested"
    PROBATION = "probation"
    FAULT = "fault"


# Each status as a small integer (the batch simulator's per-tick logs hold int8 codes): its
# place in the enumeration, so that one definition numbers them all.
STATUSES: tuple[Status, ...] = tuple(Status)
CODE: dict[Status, int] = {s: i for i, s in enumerate(STATUSES)}


def codes(status):
    """``status`` as codes of :data:`STATUSES`: one code for a :class:`Status`, an int8 array
    for an array of statuses (a batch brain's, over runs)."""
    if isinstance(status, Status):
        return CODE[status]
    import numpy as np  # only the batch simulator passes arrays

    table = np.array(STATUSES, dtype=object)
    flat = np.asarray(status).reshape(-1)
    out = np.empty(flat.shape, dtype=np.int8)
    for i, st in enumerate(table):
        out[flat == st] = i
    return out.reshape(np.shape(status))


# The statuses that name the leader they concern.
LEADER_TROUBLE = frozenset({Status.STALE, Status.LOST, Status.CONTESTED, Status.PROBATION})
BRAKING = LEADER_TROUBLE | {Status.WAITING, Status.FAULT}


def is_braking(status: str) -> bool:
    """Whether a robot with this status brakes at that tick (it has no usable leader data,
    or its tick failed).

    ``status`` is a :class:`Status` or, read from a recording, any string (one this version
    does not know does not brake).
    """
    return status in BRAKING


def is_episode(status: str) -> bool:
    """Whether this status belongs to a braking *episode*: braking after leader data had
    arrived (``waiting`` at the start of a run is not one)."""
    return status in BRAKING and status != Status.WAITING


def label(status: str, leader: str | None) -> str:
    """How a status reads for people: ``"stale:r1"``, or the status alone (``"ok"``)."""
    return f"{status}:{leader}" if leader is not None else str(status)


def from_recorded(status: str, leader: str | None) -> tuple[str, str | None]:
    """``(status, leader)`` of a recorded telemetry message: recordings made before the leader
    had its own field carry both in the status (``"stale:r1"``)."""
    if leader is None and ":" in status:
        status, _, named = status.partition(":")
        return status, named or None
    return status, leader
