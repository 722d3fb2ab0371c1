"""Read-side message types: typed, bounded JSON decoding of recorded State/Telemetry/Event.

A recording is input from outside: it may hold mutated or hostile messages. Every message on a
state, telemetry or event channel is decoded with ``msgspec.json`` into one of the Structs
below, whose field constraints refuse what the analysis cannot hold: non-finite numbers
(``NaN``/``Infinity`` are not JSON; numbers beyond the float range decode as out of range),
sequence numbers outside ``[0, 2^63 - 1]`` (they become ``int64`` arrays), times whose
nanoseconds would not fit in an ``int64`` (``|t| < 9.2e9`` s), other numbers beyond
``1e12`` (m, rad, m/s, s, Hz: no robot gets there, and extremes such as ``-1e308`` overflow the
arithmetic and plots downstream), wrong types (a string where a number goes), over-long
strings and dicts. :func:`decode` returns ``None`` for anything refused;
the reader counts it as undecodable.

Unlike the wire types (:mod:`swarm.wire.messages`) unknown fields are ignored, so recordings of a
newer version still read.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import msgspec

INT64_MAX = 2**63 - 1
MAX_T = 9.2e9  # s: |t| * 1e9 ns must fit in an int64
MAX_PAYLOAD = 1 << 20  # bytes: a recorded message larger than this is refused unread
REAL_MAX = 1e12  # bound on every other recorded number

Name = Annotated[str, msgspec.Meta(max_length=128)]
Text = Annotated[str, msgspec.Meta(max_length=256)]
Detail = Annotated[str, msgspec.Meta(max_length=4096)]
Seq = Annotated[int, msgspec.Meta(ge=0, le=INT64_MAX)]
Time = Annotated[float, msgspec.Meta(ge=-MAX_T, le=MAX_T)]
Real = Annotated[float, msgspec.Meta(ge=-REAL_MAX, le=REAL_MAX)]
Pair = tuple[Real, Real]


class RState(msgspec.Struct, frozen=True):
    """A recorded :class:`swarm.wire.messages.State` (s, m, rad, m/s, rad/s)."""

    formation: Name
    robot: Name
    seq: Seq
    t: Time
    x: Real
    y: Real
    theta: Real
    v: Real
    omega: Real


class RLinkStats(msgspec.Struct, frozen=True):
    """A recorded :class:`swarm.wire.messages.LinkStats` (counts; ``age`` and its parts
    ``latency``, ``queueing``, ``phase`` in s; the last two, and the counts ``probations`` and
    ``resumed``, absent from older recordings)."""

    received: Seq = 0
    rejected: Seq = 0
    dropped: Seq = 0
    delivered: Seq = 0
    age: Real | None = None
    latency: Real | None = None
    seq: Seq | None = None
    queueing: Real | None = None
    phase: Real | None = None
    probations: Seq = 0
    resumed: Seq = 0


class RTelemetry(msgspec.Struct, frozen=True):
    """The fields of a recorded :class:`swarm.wire.messages.Telemetry` the reader keeps.

    ``status`` is any short string, not only a :class:`swarm.wire.status.Status`: recordings
    made before ``leader`` had its own field carry it in the status (``"stale:r1"``, see
    :func:`swarm.wire.status.from_recorded`), and a newer version may know more statuses.
    ``late`` is 0 in recordings made before it was counted.
    """

    formation: Name
    robot: Name
    seq: Seq
    t: Time
    status: Text
    saturated: bool
    links: Annotated[dict[Name, RLinkStats], msgspec.Meta(max_length=16)]
    errors: Pair | None = None
    estimate: Pair | None = None
    command: Pair | None = None
    applied: Pair | None = None
    loop_hz: Real = math.nan
    missed: Seq = 0
    faults: Seq = 0
    innovation: Real | None = None
    nis: Real | None = None
    leader: Name | None = None
    late: Seq = 0


class REvent(msgspec.Struct, frozen=True):
    """A recorded :class:`swarm.record.schemas.Event` (``t`` in s since the run epoch)."""

    t: Time
    robot: Name
    event: Annotated[str, msgspec.Meta(max_length=32)]
    detail: Detail = ""


DECODERS: dict[str, msgspec.json.Decoder[Any]] = {
    "state": msgspec.json.Decoder(RState),
    "telemetry": msgspec.json.Decoder(RTelemetry),
    "event": msgspec.json.Decoder(REvent),
}


def decode(kind: str, data: bytes | memoryview) -> RState | RTelemetry | REvent | None:
    """The message of ``kind`` (``"state"``, ``"telemetry"``, ``"event"``) in ``data``.

    Returns ``None`` if ``data`` is not JSON of that shape within the bounds above.
    """
    if len(data) > MAX_PAYLOAD:
        return None
    try:
        return DECODERS[kind].decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None


def sniff(data: bytes | memoryview) -> tuple[str, RState | RTelemetry | REvent] | None:
    """``(kind, message)`` of a message whose channel record was lost, judged by its content."""
    for kind in ("state", "telemetry", "event"):
        msg = decode(kind, data)
        if msg is not None:
            return kind, msg
    return None
