"""The chunk indexes of an MCAP file being written, kept on disk instead of in memory.

An MCAP file's summary lists one Chunk Index record per chunk, so a writer has to keep them
until it closes. ``mcap.writer.Writer`` keeps each as a Python object, about 1 KB with its
per-channel message-index offsets. A recorder that closes a chunk every 0.25 s (so a killed
process loses at most half a second) writes 14,400 chunks an hour. That is 14 MB an hour
of objects, and about 35 MB of resident memory measured over an hour of ``chain5``: a
recorder left running for a day would keep growing.

:class:`SpilledChunkIndexes` takes the writer's place for that list. Each index is appended
as its Chunk Index record bytes (the same bytes the summary will hold) to an anonymous
temporary file, which the operating system deletes when it is closed or the process ends,
even by SIGKILL. At close the writer iterates it once to build the summary. Memory stays flat,
whatever the length of the run. No library offers this: the MCAP format needs every index at
the end, and the mcap writer has no option for where to keep them.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.records import ChunkIndex
from mcap.writer import Writer

_RECORD_HEADER = 9  # opcode (1 byte) and record length (8 bytes)
_ATTRIBUTE = "_Writer__chunk_indices"  # mcap.writer.Writer's private list (mcap 1.x)


class SpilledChunkIndexes:
    """A list of ``ChunkIndex`` records, with only ``append``, ``len`` and iteration, kept
    in a temporary file (see the module docstring)."""

    def __init__(self) -> None:
        self._file = tempfile.TemporaryFile(prefix="swarm-chunk-index-")  # noqa: SIM115
        self._builder = RecordBuilder()
        self._count = 0

    def append(self, index: ChunkIndex) -> None:
        index.write(self._builder)
        self._file.seek(0, 2)  # iteration may have moved the position
        self._file.write(self._builder.end())
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[ChunkIndex]:
        self._file.flush()
        self._file.seek(0)
        stream = ReadDataStream(self._file)
        for _ in range(self._count):
            stream.read(_RECORD_HEADER)
            yield ChunkIndex.read(stream)

    def close(self) -> None:
        self._file.close()


def spill_chunk_indexes(writer: Writer) -> SpilledChunkIndexes:
    """Make ``writer`` (not yet written to) keep its chunk indexes in a
    :class:`SpilledChunkIndexes`, returned so that its owner closes it after ``finish``.

    Raises ``RuntimeError`` if this mcap version keeps them elsewhere, so that a change of the
    library fails loudly in the tests instead of quietly growing memory again.
    """
    current = getattr(writer, _ATTRIBUTE, None)
    if not isinstance(current, list) or current:
        raise RuntimeError(f"mcap.writer.Writer no longer keeps its chunk indexes in an empty "
                           f"list {_ATTRIBUTE}: swarm.record.chunkindex needs updating")
    spilled = SpilledChunkIndexes()
    setattr(writer, _ATTRIBUTE, spilled)
    return spilled
