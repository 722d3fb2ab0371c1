"""MCAP records read one by one, surviving damage: verified chunks and resynchronisation.

:class:`Scanner` walks the data section of an MCAP file (https://mcap.dev/spec) record by
record with bounded reads (one record, at most one chunk, in memory at a time). A record that
does not parse exactly, or a chunk whose CRC fails, is *damaged*: the scanner notes where, and
resynchronises on the next plausible record instead of stopping. A plausible record is a known
opcode with a length that fits in the file and a body that parses exactly, followed by another
plausible header (or the end of the file); for a chunk, a CRC that checks (strong); a lone
message record is never a resynchronisation point (any bytes parse as one). Candidates are
tried in this order: the end the damaged record claims for itself (right whenever the damage
spared its length field), the chunk offsets of a verified summary, then every byte offset that
looks like a record header.

A single flipped bit in a chunk's opcode or length field costs nothing: a chunk carries its own
inner lengths and CRC, so it is also tried as a self-delimited chunk at the same offset.
"""

from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import BinaryIO

import lz4.frame
import zstandard

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
CHUNK_INDEX, ATTACHMENT, STATISTICS, METADATA, DATA_END = 8, 9, 0x0B, 0x0C, 0x0F
KNOWN = frozenset(range(0x01, 0x10))
# What the data section may hold (summary records only come after its data end record).
DATA_RECORDS = frozenset((HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX,
                          ATTACHMENT, METADATA, DATA_END))
MAX_RECORD = 1 << 30  # bytes: a longer record is taken as damage (our chunks are ~256 KiB)
MAX_SMALL = 64 << 20  # bytes: longest record read while resynchronising, or not an attachment
MAX_UNCOMPRESSED = 128 << 20  # bytes: a chunk may not claim to inflate beyond this

_HDR = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, compression length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_FOOTER = struct.Struct("<BQQQI")
# A record header whose length is below 2^40: the opcode, 5 free bytes and 3 zero bytes.
Found = tuple[int, object, int]  # opcode, content, offset of the next record
_CANDIDATE = re.compile(rb"(?=[\x01-\x0f][\x00-\xff]{5}\x00\x00\x00)", re.DOTALL)


class Broken(ValueError):
    """A record that does not parse."""


def _str(buf: bytes, off: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, off)
    end = off + 4 + n
    if end > len(buf):
        raise Broken("string runs past its record")
    return buf[off + 4:end].decode("utf-8"), end


def _map(buf: bytes, off: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, off)
    end, off = off + 4 + n, off + 4
    if end > len(buf):
        raise Broken("map runs past its record")
    out = {}
    while off < end:
        k, off = _str(buf, off)
        v, off = _str(buf, off)
        out[k] = v
    if off != end:
        raise Broken("map length does not match its entries")
    return out, end


def parse_record(op: int, body: bytes) -> tuple | None:
    """The fields of a non-chunk record that parses exactly, else raises :class:`Broken`.

    Returns ``("schema", id, name, encoding, data)``, ``("channel", id, schema id, topic,
    encoding)``, ``("message", channel id, log time, publish time, data)``, ``("metadata", name,
    map)``, ``("attachment", name, data)``, ``("end",)`` for data end and footer, or ``None``
    for the records the reader skips (header, message indexes). Summary records are refused:
    they have no place in the data section.
    """
    try:
        if op == MESSAGE:
            if len(body) < _MSG.size:
                raise Broken("message record too short")
            cid, _, log, pub = _MSG.unpack_from(body, 0)
            return ("message", cid, log, pub, body[_MSG.size:])
        if op == SCHEMA:
            (sid,) = _U16.unpack_from(body, 0)
            name, off = _str(body, 2)
            enc, off = _str(body, off)
            (n,) = _U32.unpack_from(body, off)
            end, rec = off + 4 + n, ("schema", sid, name, enc, body[off + 4:off + 4 + n])
        elif op == CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, off = _str(body, 4)
            enc, off = _str(body, off)
            _, end = _map(body, off)
            rec = ("channel", cid, sid, topic, enc)
        elif op == METADATA:
            name, off = _str(body, 0)
            data, end = _map(body, off)
            rec = ("metadata", name, data)
        elif op == ATTACHMENT:
            name, off = _str(body, 16)
            _, off = _str(body, off)
            (n,) = _U64.unpack_from(body, off)
            data, off = body[off + 8:off + 8 + n], off + 8 + n
            (crc,) = _U32.unpack_from(body, off)
            end, rec = off + 4, ("attachment", name, data)
            if crc and zlib.crc32(body[:off]) != crc:
                raise Broken("attachment CRC mismatch")
        elif op == HEADER:
            _, off = _str(body, 0)
            _, end = _str(body, off)
            rec = None
        elif op == MESSAGE_INDEX:
            (n,) = _U32.unpack_from(body, 2)
            end, rec = 6 + n, None
            if n % 16:
                raise Broken("message index entries are not 16 bytes")
        elif op in (DATA_END, FOOTER):
            end, rec = (4 if op == DATA_END else 20), ("end",)
        else:
            raise Broken(f"opcode {op:#x} is not a record here")
    except (struct.error, UnicodeDecodeError) as exc:
        raise Broken(str(exc)) from None
    if end != len(body):
        raise Broken("record length does not match its fields")
    return rec


def open_chunk(body: bytes, outer: bool = False) -> bytes:
    """The verified, decompressed records of a chunk record's ``body``; raises :class:`Broken`.

    The body must be exactly the chunk's fields (its inner records length fits its outer
    length; with ``outer``, the records run to the end of ``body`` whatever that field says)
    and its records must match the chunk's CRC (when it has one) and size.
    """
    try:
        _, _, size, crc, n = _CHUNK_HEAD.unpack_from(body, 0)
        if n > 8:
            raise Broken("unknown chunk compression")
        compression = body[32:32 + n].decode("ascii")
        (length,) = _U64.unpack_from(body, 32 + n)
    except (struct.error, UnicodeDecodeError) as exc:
        raise Broken(str(exc)) from None
    start = 40 + n
    if outer and not crc:
        raise Broken("a chunk without CRC needs its own records length")
    if start + length != len(body) and not outer:
        raise Broken("chunk length does not match its records")
    if size > MAX_UNCOMPRESSED:
        raise Broken("chunk claims to inflate beyond the limit")
    data = body[start:]
    try:
        # The compressed frame must end where the chunk does: a decompressor ignores trailing
        # bytes, so a too-long records length would otherwise swallow the next records.
        if compression == "zstd":
            # A frame that states a larger size than the chunk's would allocate it first.
            stated = zstandard.frame_content_size(data)
            if stated == -1:
                data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
            elif stated != size:
                raise Broken("chunk size does not match its zstd frame")
            else:
                z = zstandard.ZstdDecompressor().decompressobj()
                data = z.decompress(data)
                if z.unused_data or not z.eof:
                    raise Broken("chunk records do not end with their zstd frame")
        elif compression == "lz4":
            z = lz4.frame.LZ4FrameDecompressor()
            data = z.decompress(data, max_length=size)
            if z.unused_data or not z.eof:
                raise Broken("chunk records do not end with their lz4 frame")
        elif compression != "":
            raise Broken(f"unknown chunk compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError, ValueError, MemoryError) as exc:
        raise Broken(f"chunk does not decompress: {exc}") from None
    if len(data) != size:
        raise Broken("chunk size does not match its header")
    if crc and zlib.crc32(data) != crc:
        raise Broken("chunk CRC mismatch")
    return data


def chunk_records(data: bytes) -> Iterator[tuple]:
    """The parsed records (see :func:`parse_record`) inside a chunk's decompressed ``data``."""
    off, n = 0, len(data)
    unpack = _HDR.unpack_from
    while off < n:
        if off + 9 > n:
            raise Broken("chunk ends inside a record header")
        op, length = unpack(data, off)
        end = off + 9 + length
        if end > n:
            raise Broken("record runs past its chunk")
        if op == MESSAGE and length >= _MSG.size:  # the hot path, without a body copy
            cid, _, log, pub = _MSG.unpack_from(data, off + 9)
            yield ("message", cid, log, pub, data[off + 31:end])
        else:
            rec = parse_record(op, data[off + 9:end])
            if rec is not None:
                yield rec
        off = end


@dataclass
class Summary:
    """What a verified summary section holds: channels, schemas, chunk offsets, count."""

    schemas: list[tuple] = field(default_factory=list)
    channels: list[tuple] = field(default_factory=list)
    chunk_starts: list[int] = field(default_factory=list)
    message_count: int = 0


def read_summary(f: BinaryIO, size: int) -> Summary | None:
    """The file's summary if its footer and summary CRC check, else ``None``."""
    foot = size - len(MAGIC) - _FOOTER.size
    if foot < len(MAGIC):
        return None
    f.seek(foot)
    tail = f.read(_FOOTER.size + len(MAGIC))
    if tail[-len(MAGIC):] != MAGIC:
        return None
    op, length, start, _, crc = _FOOTER.unpack_from(tail, 0)
    if op != FOOTER or length != 20 or not len(MAGIC) < start < foot or foot - start > 1 << 28:
        return None
    f.seek(start)
    data = f.read(foot - start)
    if not crc or zlib.crc32(tail[:25], zlib.crc32(data)) != crc:
        return None  # unverifiable summaries are not trusted: the data section has it all
    out, off = Summary(), 0
    try:
        while off < len(data):
            op, length = _HDR.unpack_from(data, off)
            body = data[off + 9:off + 9 + length]
            if op == SCHEMA or op == CHANNEL:
                rec = parse_record(op, body)
                (out.schemas if op == SCHEMA else out.channels).append(rec)
            elif op == CHUNK_INDEX:
                out.chunk_starts.append(_U64.unpack_from(body, 16)[0])
            elif op == STATISTICS:
                out.message_count = _U64.unpack_from(body, 0)[0]
            off += 9 + length
    except (struct.error, Broken):
        return None
    out.chunk_starts.sort()
    return out


class Scanner:
    """Reads the records of an open MCAP file at byte offsets, tolerating damage.

    Parameters
    ----------
    f : binary file
        The MCAP file, opened for reading.
    size : int
        Its size (bytes).
    hints : list of int
        Sorted byte offsets of chunks known from a verified summary (resynchronisation points).
    """

    def __init__(self, f: BinaryIO, size: int, hints: list[int] | None = None) -> None:
        self.f, self.size, self.hints = f, size, hints or []

    def _read(self, pos: int, n: int) -> bytes:
        self.f.seek(pos)
        return self.f.read(n)

    def _plausible_header(self, pos: int) -> bool:
        if pos == self.size:
            return True
        head = self._read(pos, 9)
        if len(head) < 9:
            return False
        op, length = _HDR.unpack(head)
        return op in KNOWN and length <= self.size - pos - 9

    def _chunk(self, pos: int, claimed: int | None) -> tuple[bytes, int] | None:
        """The chunk at ``pos`` judged by its inner lengths and CRC, whatever its header says.

        ``claimed``: the record length its header gives, if its opcode says chunk; tried when
        the chunk's own records length (one of its fields) took the damage instead. Without a
        CRC a chunk is accepted only if both lengths agree.
        """
        head = self._read(pos + 9, 40 + 8)
        if len(head) < 40:
            return None
        _, _, _, crc, n = _CHUNK_HEAD.unpack_from(head, 0)
        if n > 8 or len(head) < 40 + n:
            return None
        inner = 40 + n + _U64.unpack_from(head, 32 + n)[0]
        room = min(self.size - pos - 9, MAX_RECORD)
        tries = [(inner, False)] if inner <= room and (crc or inner == claimed) else []
        if crc and claimed is not None and claimed != inner and 40 + n <= claimed <= room:
            tries.append((claimed, True))
        for total, outer in tries:
            try:
                return open_chunk(self._read(pos + 9, total), outer), pos + 9 + total
            except Broken:
                pass
        return None

    def record(self, pos: int, strict: bool = False) -> Found | None:
        """``(opcode, content, next offset)`` of the record at ``pos``, or ``None`` if damaged.

        ``content`` is the decompressed records of a chunk, else :func:`parse_record`'s tuple.
        ``strict`` (when resynchronising): lone messages are refused, a chunk needs its CRC and
        any other record must be followed by a plausible header.
        """
        head = self._read(pos, 9)
        op, length = _HDR.unpack(head) if len(head) == 9 else (0, 0)
        # A chunk is tried first, also where the opcode says otherwise (it may be the damage):
        # any bytes parse as a message. Other records parse strictly, so they are tried first.
        chunk_first = op == CHUNK or op == MESSAGE or op not in DATA_RECORDS
        if chunk_first:
            found = self._chunk(pos, length if op == CHUNK and not strict else None)
            if found is not None:
                return CHUNK, found[0], found[1]
        if op in DATA_RECORDS and op != CHUNK and not (strict and op == MESSAGE):
            limit = MAX_RECORD if op == ATTACHMENT and not strict else MAX_SMALL
            if length <= min(self.size - pos - 9, limit):
                nxt = pos + 9 + length
                try:
                    rec = parse_record(op, self._read(pos + 9, length))
                    if not strict or op == FOOTER or self._plausible_header(nxt):
                        return op, rec, nxt
                except Broken:
                    pass
        found = None if chunk_first else self._chunk(pos, None)
        return None if found is None else (CHUNK, found[0], found[1])

    def resync(self, pos: int, claimed_end: int | None) -> tuple[int, Found] | None:
        """The first plausible record after the damaged one at ``pos``: ``(offset, record)``."""
        tried = set()
        first = [claimed_end] if claimed_end is not None and pos < claimed_end < self.size else []
        first += [h for h in self.hints if h > pos][:1]
        for cand in first:
            tried.add(cand)
            rec = self.record(cand, strict=True)
            if rec is not None:
                return cand, rec
        block, start = 1 << 20, pos + 1
        while start < self.size:
            buf = self._read(start, block + 8)
            for m in _CANDIDATE.finditer(buf):
                if m.start() >= block:
                    break
                cand = start + m.start()
                if cand in tried:
                    continue
                rec = self.record(cand, strict=True)
                if rec is not None:
                    return cand, rec
            start += block
        return None

    def looks_like_chunk(self, pos: int) -> bool:
        """Whether the (damaged) record at ``pos`` has a chunk's opcode."""
        return self._read(pos, 1) == bytes([CHUNK])

    def claimed_end(self, pos: int) -> int | None:
        """Where the record at ``pos`` says it ends (its length field), if inside the file."""
        head = self._read(pos, 9)
        if len(head) < 9:
            return None
        end = pos + 9 + _HDR.unpack(head)[1]
        return end if end <= self.size else None
