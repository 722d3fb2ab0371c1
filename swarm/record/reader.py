"""Read a run's MCAP file back: per-robot state and telemetry arrays, events, config.

Every file is read the same way, as a stream of records in file order with bounded reads
(:class:`swarm.record.mcapscan.Scanner`): cleanly closed, truncated (the recorder was killed,
or is still writing) or damaged. A damaged chunk or record costs that chunk or record and no
more: the reader skips it and resynchronises on the next record. A verified summary adds its
copies of the channel and schema records (a damaged chunk may have held the originals); where
neither survives, messages on the lost channels are attributed by their content (a state or
telemetry message names its formation and robot). :attr:`Run.truncated` is True when anything
was lost and :attr:`Run.error` says what.

Messages on the state, telemetry and event channels are decoded and bounded by
:mod:`swarm.record.decode`; the rest are counted by topic. States and telemetry go straight
into compact column buffers (:mod:`swarm.record.columns`), so memory follows the arrays built,
not the file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from swarm.net import keys
from swarm.record import mcapscan, schemas
from swarm.record.columns import (
    RobotStates,
    StateBuffer,
    TelemetryBuffer,
    TelemetryLog,
)
from swarm.record.decode import INT64_MAX, decode, sniff

__all__ = ["RobotStates", "Run", "TelemetryLog", "read_run"]
MAGIC = mcapscan.MAGIC
MAX_ATTACHMENT = 16 << 20  # bytes: larger attachments are not kept


@dataclass
class Run:
    """A recording.

    ``states[robot]``: :class:`RobotStates` arrays; ``telemetry[robot]``: a
    :class:`TelemetryLog` (arrays; indexing gives message dicts) whose receive times are also
    in ``telemetry_log_time[robot]``; ``events``: recorder events (dicts ``t, robot, event,
    detail``); ``config_text`` and ``epoch_ns`` from the ``swarm/<formation>/meta`` metadata;
    ``messages``: messages recovered (every topic); ``other_topics``: message counts on
    channels that are not the formation's state / telemetry / events; ``undecodable``:
    messages on known channels refused by :mod:`swarm.record.decode` (skipped);
    ``damaged``: byte offsets of the damaged stretches skipped; ``attributed``: messages
    whose channel record was lost, attributed by content; ``ending``: why reading stopped
    before the end of the data section (no footer, an incomplete last record), ``None`` if it
    got there; ``truncated``: something was lost (damage or an early end), ``error`` says
    what.
    """

    path: Path
    formation: str | None = None
    states: dict[str, RobotStates] = field(default_factory=dict)
    telemetry: dict[str, TelemetryLog] = field(default_factory=dict)
    telemetry_log_time: dict[str, Any] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    config_text: str | None = None
    epoch_ns: int | None = None
    meta: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    truncated: bool = False
    error: str | None = None
    messages: int = 0
    other_topics: dict[str, int] = field(default_factory=dict)
    visual_topics: dict[str, int] = field(default_factory=dict)  # Foxglove /tf and /scene
    undecodable: int = 0
    damaged: list[int] = field(default_factory=list)
    attributed: int = 0
    ending: str | None = None

    @property
    def robots(self) -> list[str]:
        """Every robot with states or telemetry, sorted."""
        return sorted(set(self.states) | set(self.telemetry))


class _Collector:
    """Sorts messages into the run as they are read."""

    def __init__(self, run: Run) -> None:
        self.run = run
        self.schemas: dict[int, tuple[str, str]] = {}  # id -> (name, encoding)
        self.channels: dict[int, tuple[int, str, str]] = {}  # id -> (schema id, topic, enc)
        self.routes: dict[int, tuple] = {}  # channel id -> how its messages are handled
        self.states: dict[str, StateBuffer] = {}
        self.telemetry: dict[str, TelemetryBuffer] = {}
        self.formations: list[str] = []

    # -- records ------------------------------------------------------------------------------

    def record(self, rec: tuple) -> None:
        kind = rec[0]
        if kind == "message":
            self.message(rec[1], rec[2], rec[3], rec[4])
        elif kind == "schema":
            self.schemas.setdefault(rec[1], (rec[2], rec[3]))
        elif kind == "channel":
            # The first definition wins: ids are unique in a file, later copies are repeats.
            if rec[1] not in self.channels:
                self.channels[rec[1]] = (rec[2], rec[3], rec[4])
                self.routes.pop(rec[1], None)
        elif kind == "metadata":
            self.metadata(rec[1], rec[2])
        elif kind == "attachment" and len(rec[2]) <= MAX_ATTACHMENT:
            self.run.attachments[rec[1]] = bytes(rec[2])

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self.run.meta[name] = dict(data)
        parts = name.split("/")
        if len(parts) == 3 and parts[0] == keys.PREFIX and parts[2] == "meta":
            if self.run.formation is None:
                self.run.formation = data.get("formation", parts[1])
            if "config" in data:
                self.run.config_text = data["config"]
            if "epoch_ns" in data:
                try:
                    self.run.epoch_ns = int(data["epoch_ns"])
                except ValueError:
                    pass

    # -- messages -----------------------------------------------------------------------------

    def _route(self, cid: int) -> tuple:
        """``(kind, formation, robot, topic)`` for the messages of channel ``cid``."""
        channel = self.channels.get(cid)
        if channel is None:
            return ("orphan", None, None, f"(lost channel {cid})")
        sid, topic, encoding = channel
        name = self.schemas.get(sid, ("", ""))[0]
        parsed = keys.parse(topic)
        if encoding == "json":
            if parsed is not None and parsed[2] == "state" and name == schemas.STATE:
                return ("state", parsed[0], parsed[1], topic)
            if parsed is not None and parsed[2] == "telemetry" and name == schemas.TELEMETRY:
                return ("telemetry", parsed[0], parsed[1], topic)
            if name == schemas.EVENT and _is_events_topic(topic):
                return ("event", None, None, topic)
        if name in schemas.FOXGLOVE_SCHEMAS:
            return ("visual", None, None, topic)
        return ("other", None, None, topic)

    def message(self, cid: int, log_time: int, publish_time: int, data: bytes) -> None:
        run = self.run
        run.messages += 1
        route = self.routes.get(cid)
        if route is None:
            route = self.routes[cid] = self._route(cid)
        kind, formation, robot, topic = route
        if kind == "visual":
            run.visual_topics[topic] = run.visual_topics.get(topic, 0) + 1
            return
        if kind == "other":
            run.other_topics[topic] = run.other_topics.get(topic, 0) + 1
            return
        if kind == "orphan":
            # The channel record went with a damaged chunk: judge the message by its content.
            found = sniff(data)
            if found is None:
                run.other_topics[topic] = run.other_topics.get(topic, 0) + 1
                return
            kind, msg = found
            if kind != "event":
                formation, robot = msg.formation, msg.robot
            run.attributed += 1
        else:
            msg = decode(kind, data)
        if msg is None or log_time > INT64_MAX or publish_time > INT64_MAX:
            run.undecodable += 1
            return
        if kind == "event":
            run.events.append(msgspec.structs.asdict(msg))
            return
        if msg.formation != formation or msg.robot != robot:
            run.undecodable += 1  # a message naming another robot than its channel
            return
        if kind == "state":
            buf = self.states.get(robot)
            if buf is None:
                buf = self.states[robot] = StateBuffer()
            buf.add(msg, log_time, publish_time)
        else:
            buf = self.telemetry.get(robot)
            if buf is None:
                buf = self.telemetry[robot] = TelemetryBuffer(robot)
            if not buf.add(msg, log_time):
                run.undecodable += 1
                return
        if formation not in self.formations:
            self.formations.append(formation)

    def finish(self) -> Run:
        run = self.run
        if run.formation is None and self.formations:
            run.formation = self.formations[0]
        # Buffers are dropped as they become arrays, so the two are never all held at once.
        for robot in list(self.states):
            run.states[robot] = self.states.pop(robot).finish()
        for robot in list(self.telemetry):
            log = run.telemetry[robot] = self.telemetry.pop(robot).finish()
            run.telemetry_log_time[robot] = log.log_time
        return run


def _is_events_topic(topic: str) -> bool:
    parts = topic.split("/")
    return len(parts) == 3 and parts[0] == keys.PREFIX and parts[2] == "events" and bool(parts[1])


def _magic_ok(head: bytes) -> bool:
    """The magic, allowing one flipped bit (the rest of the file may be intact)."""
    if len(head) < len(MAGIC):
        return False
    return sum(bin(a ^ b).count("1") for a, b in zip(head, MAGIC, strict=True)) <= 1


def read_run(path: str | os.PathLike[str], progress: Callable[[float], None] | None = None) -> Run:
    """Read the recording at ``path`` (closed cleanly, truncated, damaged or being written).

    ``progress``, if given, is called now and then with the fraction read. Raises
    ``ValueError`` if the file is not MCAP at all and ``OSError`` if it cannot be read.
    """
    from swarm.record.recovery import scan

    path = Path(path)
    col = _Collector(Run(path=path))
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        head = f.read(len(MAGIC))
        if not _magic_ok(head):
            if MAGIC.startswith(head):
                col.run.truncated = True
                col.run.error = col.run.ending = "file ends inside the magic"
                return col.finish()
            raise ValueError(f"{path}: not an MCAP file")
        scan(f, size, col, progress)
    return col.finish()
