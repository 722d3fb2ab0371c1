"""MCAP writer for a run: JSON messages with JSON Schemas, compressed chunks, bounded data loss.

Durability: messages are collected in a compressed chunk in memory; the chunk is closed and
handed to the operating system (``mcap.writer.Writer.flush`` ends the chunk in progress and
flushes the stream, then ``os.fsync``) as soon as the oldest message not yet flushed is
``flush_every / 2`` old. ``write`` checks this on every message and :meth:`RunWriter.poll`
checks it without writing, so as long as the owner calls either at least every
``flush_every / 2`` s, no message stays in process memory longer than ``flush_every`` s. A
process killed with SIGKILL therefore leaves a file whose complete chunks hold everything but
(at most) the last ``flush_every`` s; :func:`swarm.record.reader.read_run` recovers them from a
file without summary or footer.

``close`` ends the last chunk and writes the summary (schemas, channels, statistics, chunk,
metadata and attachment indexes) and the footer. Until then the chunk indexes wait in a
temporary file (:mod:`swarm.record.chunkindex`), so the writer's memory does not grow with the
length of the run.

A ``RunWriter`` is not thread-safe: one thread owns it.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path
from typing import Any

import msgspec
from mcap.writer import CompressionType, Writer

from swarm.net import keys
from swarm.record import schemas
from swarm.record.chunkindex import spill_chunk_indexes

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
PROFILE = ""
LIBRARY = "swarm-record"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class RunWriter:
    """Writes one run's MCAP file.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    flush_every : float
        Bound (s) on how long a written message may stay in memory before it reaches the file;
        see the module docstring.
    compression : ``"zstd"``, ``"lz4"`` or ``"none"``
        Chunk compression.
    chunk_size : int
        Chunks are also closed when they grow past this many uncompressed bytes.
    fsync : bool
        ``os.fsync`` after each periodic flush (survives a machine crash, not only a killed
        process); a SIGKILL-ed process needs only the flush.
    """

    def __init__(
        self, path: str | os.PathLike[str], *, flush_every: float = 0.5,
        compression: str = "zstd", chunk_size: int = 256 * 1024, fsync: bool = True,
    ) -> None:
        if not flush_every > 0:
            raise ValueError(f"flush_every must be > 0, got {flush_every!r}")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be zstd, lz4 or none, got {compression!r}")
        self.path = Path(path)
        self.flush_every = float(flush_every)
        self._fsync = fsync
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        try:
            self._writer = Writer(
                self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression],
                enable_data_crcs=True,
            )
            self._chunk_indexes = spill_chunk_indexes(self._writer)  # memory flat in long runs
            self._writer.start(profile=PROFILE, library=LIBRARY)
        except BaseException:
            self._file.close()
            raise
        self._encoder = msgspec.json.Encoder()
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[int, int] = {}
        self._pending_since: float | None = None
        self.counts: dict[str, int] = {}
        self.flushes = 0
        self.closed = False
        self._flush_os()

    # -- channels ---------------------------------------------------------------------------

    def _schema_id(self, name: str) -> int:
        sid = self._schema_ids.get(name)
        if sid is None:
            data = schemas.schema_bytes(name)  # KeyError for an unknown schema name
            sid = self._writer.register_schema(name=name, encoding=SCHEMA_ENCODING, data=data)
            self._schema_ids[name] = sid
        return sid

    def channel(self, topic: str, schema_name: str) -> int:
        """The channel id of ``topic`` (created with ``schema_name`` on first use)."""
        known = self._channels.get(topic)
        if known is not None:
            cid, name = known
            if name != schema_name:
                raise ValueError(f"topic {topic!r} has schema {name}, not {schema_name}")
            return cid
        cid = self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=self._schema_id(schema_name),
        )
        self._channels[topic] = (cid, schema_name)
        self._sequence[cid] = 0
        return cid

    # -- writing ----------------------------------------------------------------------------

    def write(
        self, topic: str, schema_name: str, obj: Any, log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Write one JSON message ``obj`` (a dict of builtins, or a msgspec Struct) on ``topic``.

        ``log_time_ns``: receive time, ns since the Unix epoch; ``publish_time_ns``: the
        sender's stamp in ns (``log_time_ns`` if not given).
        """
        self._check_open()
        cid = self.channel(topic, schema_name)
        seq = self._sequence[cid] = self._sequence[cid] + 1
        self._writer.add_message(
            channel_id=cid, log_time=int(log_time_ns),
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            data=self._encoder.encode(obj), sequence=seq & 0xFFFFFFFF,
        )
        self.counts[topic] = self.counts.get(topic, 0) + 1
        now = time.monotonic()
        if self._pending_since is None:
            self._pending_since = now
        self.poll(now)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (string to string map), flushed to the file at once."""
        self._check_open()
        self._writer.add_metadata(name=name, data={str(k): str(v) for k, v in data.items()})
        self.flush()

    def add_attachment(self, name: str, data: bytes, media_type: str = "text/plain") -> None:
        """An attachment (e.g. the config file), flushed to the file at once."""
        self._check_open()
        now = time.time_ns()
        self._writer.add_attachment(
            create_time=now, log_time=now, name=name, media_type=media_type, data=data,
        )
        self.flush()

    def write_meta(
        self, formation: str, config_text: str | None = None, epoch_ns: int | None = None,
        **extra: str,
    ) -> None:
        """The ``swarm/<formation>/meta`` metadata record: formation, epoch, config text."""
        data = {"formation": formation, **{k: str(v) for k, v in extra.items()}}
        if epoch_ns is not None:
            data["epoch_ns"] = str(int(epoch_ns))
        if config_text is not None:
            data["config"] = config_text
        self.add_metadata(keys.meta_name(formation), data)

    # -- durability -------------------------------------------------------------------------

    def poll(self, now: float | None = None) -> bool:
        """Flush if the oldest unflushed message is ``flush_every / 2`` old; True if flushed."""
        if self._pending_since is None or self.closed:
            return False
        if now is None:
            now = time.monotonic()
        if now - self._pending_since >= self.flush_every / 2:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """End the chunk in progress and hand everything written so far to the OS (fsync)."""
        self._check_open()
        self._writer.flush()
        self._flush_os()
        self._pending_since = None
        self.flushes += 1

    def _flush_os(self) -> None:
        self._file.flush()
        if self._fsync:
            with contextlib.suppress(OSError):
                os.fsync(self._file.fileno())

    def _check_open(self) -> None:
        if self.closed:
            raise ValueError(f"RunWriter for {self.path} is closed")

    # -- closing ----------------------------------------------------------------------------

    def close(self) -> None:
        """Write the summary and the footer and close the file (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.finish()
            self._flush_os()
        finally:
            self._file.close()
            self._chunk_indexes.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def total(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())
