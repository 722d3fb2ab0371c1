"""Zenoh key expressions of a formation (docs/design.md section 5), and the globs over them: every
key, glob and recording name of the system is built here."""

from __future__ import annotations

__all__ = [
    "PREFIX",
    "state_key",
    "telemetry_key",
    "alive_key",
    "formation_glob",
    "parse",
    "start_key",
    "recorder_alive_key",
    "states_glob",
    "telemetry_glob",
    "alive_glob",
    "events_topic",
    "meta_name",
]

PREFIX = "swarm"


def state_key(formation: str, robot: str) -> str:
    """``swarm/<formation>/<robot>/state``: pose, velocity, stamp, sequence."""
    return f"{PREFIX}/{formation}/{robot}/state"


def telemetry_key(formation: str, robot: str) -> str:
    """``swarm/<formation>/<robot>/telemetry``: errors, estimates, inputs, link statistics."""
    return f"{PREFIX}/{formation}/{robot}/telemetry"


def alive_key(formation: str, robot: str) -> str:
    """``swarm/<formation>/<robot>/alive``: the robot's liveliness token."""
    return f"{PREFIX}/{formation}/{robot}/alive"


def formation_glob(formation: str) -> str:
    """Everything a formation publishes: ``swarm/<formation>/**``."""
    return f"{PREFIX}/{formation}/**"


def parse(key: str) -> tuple[str, str, str] | None:
    """``(formation, robot, kind)`` of a formation key, or ``None`` if it is not one."""
    parts = key.split("/")
    if len(parts) != 4 or parts[0] != PREFIX or not all(parts[1:]):
        return None
    return parts[1], parts[2], parts[3]


def start_key(formation: str) -> str:
    """``swarm/<formation>/start``: the run's epoch, sent once every robot is alive.

    Robot ids cannot contain ``.`` (config rule), so the ``.recorder`` and ``start`` chunks
    here and below never clash with a robot's keys.
    """
    return f"{PREFIX}/{formation}/start"


def recorder_alive_key(formation: str) -> str:
    """``swarm/<formation>/.recorder/alive``: the recorder's liveliness token."""
    return f"{PREFIX}/{formation}/.recorder/alive"


def states_glob(formation: str) -> str:
    """``swarm/<formation>/*/state``: every robot's state."""
    return f"{PREFIX}/{formation}/*/state"


def telemetry_glob(formation: str) -> str:
    """``swarm/<formation>/*/telemetry``: every robot's telemetry."""
    return f"{PREFIX}/{formation}/*/telemetry"


def alive_glob(formation: str) -> str:
    """``swarm/<formation>/*/alive``: every liveliness token (robots and the recorder)."""
    return f"{PREFIX}/{formation}/*/alive"


def events_topic(formation: str) -> str:
    """``swarm/<formation>/events``: the recorder's own event channel (MCAP only)."""
    return f"{PREFIX}/{formation}/events"


def meta_name(formation: str) -> str:
    """``swarm/<formation>/meta``: the recording's metadata record (MCAP only)."""
    return f"{PREFIX}/{formation}/meta"
