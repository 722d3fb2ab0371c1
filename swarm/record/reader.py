"""Read a run's MCAP file back: per-robot state arrays, telemetry, events, config.

A cleanly closed file is read through its summary (``mcap.reader.SeekingReader``). A file
without a valid footer (the recorder was killed, or is still writing) is read as a stream,
record by record, keeping every complete record and every chunk whose CRC checks, and stopping
at the first incomplete or broken one; :attr:`Run.truncated` is then True and
:attr:`Run.error` says where reading stopped.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from swarm.net import keys
from swarm.record import schemas

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
STATE_FIELDS = ("t", "x", "y", "theta", "v", "omega")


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
class Run:
    """A recording.

    ``states[robot]``: arrays; ``telemetry[robot]``: the Telemetry messages as dicts (JSON
    builtins: tuples are lists) with their receive times in ``telemetry_log_time[robot]``;
    ``events``: recorder events (dicts ``t, robot, event, detail``); ``config_text`` and
    ``epoch_ns`` from the ``swarm/<formation>/meta`` metadata; ``messages``: messages
    recovered (every topic); ``other_topics``: message counts on channels that are not the
    formation's state / telemetry / events; ``undecodable``: messages on known channels whose
    JSON did not parse into the expected shape (skipped).
    """

    path: Path
    formation: str | None = None
    states: dict[str, RobotStates] = field(default_factory=dict)
    telemetry: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    telemetry_log_time: dict[str, np.ndarray] = field(default_factory=dict)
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

    @property
    def robots(self) -> list[str]:
        """Every robot with states or telemetry, sorted."""
        return sorted(set(self.states) | set(self.telemetry))


class _Collector:
    """Sorts messages into the run as they are read."""

    def __init__(self, run: Run) -> None:
        self.run = run
        self.states: dict[str, list[tuple]] = {}
        self.telemetry: dict[str, list[tuple[int, dict[str, Any]]]] = {}
        self.formations: list[str] = []

    def metadata(self, record: Metadata) -> None:
        self.run.meta[record.name] = dict(record.metadata)
        parts = record.name.split("/")
        if len(parts) == 3 and parts[0] == keys.PREFIX and parts[2] == "meta":
            data = record.metadata
            if self.run.formation is None:
                self.run.formation = data.get("formation", parts[1])
            if "config" in data:
                self.run.config_text = data["config"]
            if "epoch_ns" in data:
                try:
                    self.run.epoch_ns = int(data["epoch_ns"])
                except ValueError:
                    pass

    def attachment(self, record: Attachment) -> None:
        self.run.attachments[record.name] = bytes(record.data)

    def message(self, schema: Schema | None, channel: Channel, msg: Message) -> None:
        run = self.run
        run.messages += 1
        topic = channel.topic
        name = schema.name if schema is not None else ""
        parsed = keys.parse(topic)
        kind = None
        if channel.message_encoding == "json":
            if parsed is not None and parsed[2] == "state" and name == schemas.STATE:
                kind = "state"
            elif parsed is not None and parsed[2] == "telemetry" and name == schemas.TELEMETRY:
                kind = "telemetry"
            elif name == schemas.EVENT and _is_events_topic(topic):
                kind = "event"
        if kind is None and name in schemas.FOXGLOVE_SCHEMAS:
            run.visual_topics[topic] = run.visual_topics.get(topic, 0) + 1
            return
        if kind is None:
            run.other_topics[topic] = run.other_topics.get(topic, 0) + 1
            return
        try:
            obj = json.loads(msg.data)
            if not isinstance(obj, dict):
                raise ValueError("not an object")
            if kind == "state":
                row = tuple(float(obj[k]) for k in STATE_FIELDS) + (
                    int(obj["seq"]),
                    msg.log_time,
                    msg.publish_time,
                )
                self.states.setdefault(parsed[1], []).append(row)
            elif kind == "telemetry":
                self.telemetry.setdefault(parsed[1], []).append((msg.log_time, obj))
            else:
                run.events.append(obj)
        except (ValueError, KeyError, TypeError):
            run.undecodable += 1
            return
        if kind != "event" and parsed[0] not in self.formations:
            self.formations.append(parsed[0])

    def finish(self) -> Run:
        run = self.run
        if run.formation is None and self.formations:
            run.formation = self.formations[0]
        for robot, rows in self.states.items():
            columns = list(zip(*rows, strict=True))
            order = np.argsort(np.array(columns[7], dtype=np.int64), kind="stable")
            floats = [np.array(c, dtype=np.float64)[order] for c in columns[:6]]
            ints = [np.array(c, dtype=np.int64)[order] for c in columns[6:]]
            run.states[robot] = RobotStates(*floats, *ints)
        for robot, items in self.telemetry.items():
            items.sort(key=lambda it: it[0])
            run.telemetry[robot] = [obj for _, obj in items]
            run.telemetry_log_time[robot] = np.array([lt for lt, _ in items], dtype=np.int64)
        return run


def _is_events_topic(topic: str) -> bool:
    parts = topic.split("/")
    return len(parts) == 3 and parts[0] == keys.PREFIX and parts[2] == "events" and bool(parts[1])


def _read_indexed(f: io.BufferedReader, col: _Collector, progress=None) -> None:
    reader = SeekingReader(f, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        raise ValueError("no summary")
    total = summary.statistics.message_count if summary.statistics else 0
    for i, (schema, channel, msg) in enumerate(reader.iter_messages(log_time_order=False)):
        col.message(schema, channel, msg)
        if progress is not None and total and i % 5000 == 0:
            progress(i / total)
    for md in reader.iter_metadata():
        col.metadata(md)
    for att in reader.iter_attachments():
        col.attachment(att)


def _read_stream(
    f: io.BufferedReader,
    size: int,
    col: _Collector,
    progress=None,
) -> tuple[bool, str | None]:
    """Read records in file order; ``(truncated, why)``. Only complete records are used."""
    f.seek(0)
    head = f.read(len(MAGIC))
    if head != MAGIC:
        if MAGIC.startswith(head):
            return True, "file ends inside the magic"
        raise ValueError(f"{f.name}: not an MCAP file")
    schemas_: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}

    def on_record(rec: Any) -> None:
        if isinstance(rec, Schema):
            schemas_[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            channel = channels.get(rec.channel_id)
            if channel is None:
                raise ValueError(f"message on unknown channel {rec.channel_id}")
            col.message(schemas_.get(channel.schema_id), channel, rec)
        elif isinstance(rec, Metadata):
            col.metadata(rec)
        elif isinstance(rec, Attachment):
            col.attachment(rec)

    pos = len(MAGIC)
    while True:
        header = f.read(9)
        if len(header) == 0:
            return True, f"no footer (file ends after {pos} bytes)"
        if len(header) < 9:
            return True, f"file ends inside a record header at byte {pos}"
        opcode, length = struct.unpack("<BQ", header)
        if length > size - pos - 9:
            return True, f"record at byte {pos} (opcode {opcode:#x}) is incomplete"
        body = f.read(length)
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.CHUNK:
                chunk = Chunk.read(stream)
                records = breakup_chunk(chunk, validate_crc=True)
                for rec in records:
                    on_record(rec)
            elif opcode == Opcode.SCHEMA:
                on_record(Schema.read(stream))
            elif opcode == Opcode.CHANNEL:
                on_record(Channel.read(stream))
            elif opcode == Opcode.MESSAGE:
                on_record(Message.read(stream, length))
            elif opcode == Opcode.METADATA:
                on_record(Metadata.read(stream))
            elif opcode == Opcode.ATTACHMENT:
                on_record(Attachment.read(stream))
            elif opcode == Opcode.FOOTER:
                if f.read(len(MAGIC)) == MAGIC:
                    return False, None
                return True, "file ends after the footer without the closing magic"
        except Exception as exc:  # noqa: BLE001 - any broken record ends the readable part
            return True, f"broken record at byte {pos} (opcode {opcode:#x}): {exc}"
        pos += 9 + length
        if progress is not None and size:
            progress(pos / size)


def read_run(path: str | os.PathLike[str], progress: Callable[[float], None] | None = None) -> Run:
    """Read the recording at ``path`` (closed cleanly, truncated, or still being written).

    ``progress``, if given, is called now and then with the fraction read. Raises
    ``ValueError`` if the file is not MCAP at all and ``OSError`` if it cannot be read.
    """
    path = Path(path)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        col = _Collector(Run(path=path))
        if size >= 2 * len(MAGIC):
            f.seek(size - len(MAGIC))
            if f.read(len(MAGIC)) == MAGIC:
                try:
                    _read_indexed(f, col, progress)
                    return col.finish()
                except Exception:  # noqa: BLE001 - no usable summary: read as a stream
                    pass
        col = _Collector(Run(path=path))
        truncated, why = _read_stream(f, size, col, progress)
        col.run.truncated = truncated
        col.run.error = why
        return col.finish()
