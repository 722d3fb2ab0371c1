"""Wire messages: msgspec Structs, msgpack on the wire, validated on the way in.

Every robot publishes a :class:`State` and a :class:`Telemetry` each control tick (a leader's
telemetry has no errors, estimate or links: it carries the loop's statistics and faults); with
the config's ``telemetry_batch = n > 1`` its telemetry goes out as a list of the last ``n``
ticks' messages every ``n`` ticks (:func:`decode_telemetry_batch` reads either form).
Times are seconds since the run's shared epoch (``t``), positions in m, angles in rad,
velocities in m/s and rad/s.

Decoding is strict and bounded, because anyone who reaches the router can send anything: a
payload longer than :data:`MAX_PAYLOAD`, one that does not decode into the schema (strings
longer than :data:`MAX_NAME`, more than :data:`MAX_LINKS` links, a sequence number outside
``[0, 2**63)``, a status that is not a :class:`~swarm.wire.status.Status`), one that carries
a non-finite number or one beyond :data:`MAX_MAGNITUDE`, or one that names another formation
or robot than its key raises :class:`WireError` with the reason; callers count it and drop
the sample. Whether a well-formed message is *plausible* (its stamp near the receiver's
clock, its speeds within the formation's limits, its sequence number consistent with its
stamp) is :mod:`swarm.wire.bounds`' question.
"""

from __future__ import annotations

import math
import re
from typing import Annotated

import msgspec

from swarm.wire.status import Status

__all__ = [
    "MAX_PAYLOAD",
    "MAX_NAME",
    "MAX_LINKS",
    "MAX_BATCH",
    "MAX_MAGNITUDE",
    "State",
    "LinkStats",
    "Telemetry",
    "WireError",
    "encode",
    "decode_state",
    "decode_telemetry_batch",
    "Start",
    "decode_start",
]

MAX_PAYLOAD = 64 * 1024  # bytes; a telemetry message with two links is about 300
MAX_NAME = 64  # characters of a formation or robot id, a link's key
MAX_LINKS = 8  # leaders of one follower (l-l has two)
MAX_BATCH = 50  # telemetry messages of one batch: 50 with 8 links stay under MAX_PAYLOAD
MAX_MAGNITUDE = 1e9  # no float of this system is larger (s, m, rad, m/s, Hz); ns stay in int64

Count = Annotated[int, msgspec.Meta(ge=0, le=2**63 - 1)]
Name = Annotated[str, msgspec.Meta(max_length=MAX_NAME)]
# Bounded in the schema, so msgspec refuses NaN, infinities and huge values while it decodes
# (in C): a walk over the decoded fields in Python cost more than the decoding itself.
Num = Annotated[float, msgspec.Meta(ge=-MAX_MAGNITUDE, le=MAX_MAGNITUDE)]
Pair = tuple[Num, Num]


class State(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A robot's state at one tick of its loop."""

    formation: Name
    robot: Name
    seq: Count
    t: Num
    x: Num
    y: Num
    theta: Num
    v: Num
    omega: Num


class LinkStats(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Statistics of the data path from one leader to this follower.

    ``received``: samples that arrived from the network; ``rejected``: payloads refused by
    validation; ``dropped``: lost by the injected impairment; ``delivered``: handed to the
    follower's loop; ``age``: age (s) of the newest delivered leader sample at this tick
    (tick time minus its stamp), or ``None`` before the first one, and its three parts,
    ``age = latency + queueing + phase``: ``latency``, the network's share (arrival minus
    stamp, the arrival being the router's stamp of the sample: the publication and the hop
    to the router); ``queueing``, the injected impairment delay it waited (release minus
    arrival; 0 on an ideal link); ``phase``, the time from its release to this tick (the hop
    from the router, the wait for the tick, plus the periods it has been held since);
    ``seq``: that sample's sequence number (a change from one tick to the next marks a
    delivery). ``queueing`` and ``phase`` are ``None`` in telemetry from before they existed.
    ``probations``: times the leader's stream came back away from where it was predicted (put
    on probation, :mod:`swarm.wire.stream`); ``resumed``: streams taken after probation (a
    restarted leader, or one back from a long silence); both 0 in older telemetry.
    """

    received: Count = 0
    rejected: Count = 0
    dropped: Count = 0
    delivered: Count = 0
    age: Num | None = None
    latency: Num | None = None
    seq: Count | None = None
    queueing: Num | None = None
    phase: Num | None = None
    probations: Count = 0
    resumed: Count = 0


class Telemetry(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What a follower perceived and decided at one tick, and how its loop and links fare.

    ``status``: the tick's :class:`~swarm.wire.status.Status`; ``leader``: the leader it
    concerns when it names one (``stale``, ``lost``, ``contested``), else ``None``. ``faults``:
    ticks that failed so far (each one braked).
    ``loop_hz``, ``missed``, ``late``: the loop's smoothed rate (Hz), and so far its slots
    skipped (missed deadlines) and its ticks run more than half a period after their slot
    (late; the robot process counts them, the simulator's loop is never late).
    ``innovation`` and ``nis``: the observer's range innovation (m) and normalized innovation
    squared at this tick (``None`` without an observer; ``nis`` also for Luenberger).
    """

    formation: Name
    robot: Name
    seq: Count
    t: Num
    status: Status
    errors: Pair | None
    estimate: Pair | None
    command: Pair
    applied: Pair
    saturated: bool
    links: Annotated[dict[Name, LinkStats], msgspec.Meta(max_length=MAX_LINKS)]
    loop_hz: Num
    missed: Count
    faults: Count = 0
    innovation: Num | None = None
    nis: Num | None = None
    leader: Name | None = None
    late: Count = 0


class WireError(ValueError):
    """A payload refused on the way in; ``str`` says why."""


_encoder = msgspec.msgpack.Encoder()
_state_decoder = msgspec.msgpack.Decoder(State)
# A telemetry payload is one message (a map) or a batch of them (an array, oldest first).
_batch_decoder = msgspec.msgpack.Decoder(
    Telemetry | Annotated[list[Telemetry], msgspec.Meta(min_length=1, max_length=MAX_BATCH)])


def encode(msg: State | Telemetry | list[Telemetry] | Start) -> bytes:
    """msgpack bytes of a message (or of a batch of telemetry messages, or a start signal)."""
    return _encoder.encode(msg)


_OUT_OF_RANGE = re.compile(r"Expected `float` [<>]= ")


def _form(decoder: msgspec.msgpack.Decoder, what: str, payload: bytes):
    """The message of ``payload`` if its size and schema are right, else :class:`WireError`."""
    if len(payload) > MAX_PAYLOAD:
        raise WireError(f"{what} of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    try:
        return decoder.decode(payload)
    except msgspec.ValidationError as exc:
        text = str(exc)
        if _OUT_OF_RANGE.match(text):  # a bound of Num: NaN fails both
            where = text.rpartition(" - at ")[2]
            raise WireError(f"{what} carries a non-finite or out-of-range number at "
                            f"{where[:80]}") from None
        raise WireError(f"undecodable {what}: {text[:120]}") from None
    except msgspec.DecodeError as exc:
        raise WireError(f"undecodable {what}: {str(exc)[:120]}") from None


def _decode(decoder: msgspec.msgpack.Decoder, what: str, payload: bytes, formation: str,
            robot: str):
    msg = _form(decoder, what, payload)
    if msg.formation != formation or msg.robot != robot:
        raise WireError(f"{what} names {msg.formation}/{msg.robot} on {formation}/{robot}'s key")
    return msg


def decode_state(payload: bytes, formation: str, robot: str) -> State:
    """Decode and validate a :class:`State` published on ``robot``'s state key."""
    return _decode(_state_decoder, "state", payload, formation, robot)


def decode_telemetry_batch(payload: bytes, formation: str, robot: str) -> list[Telemetry]:
    """The telemetry messages of a payload on ``robot``'s telemetry key, oldest first: one
    message, or a batch of at most :data:`MAX_BATCH` (a robot with ``telemetry_batch > 1``).
    Every message of a batch must name the key's formation and robot, else
    :class:`WireError` for the whole payload."""
    msg = _form(_batch_decoder, "telemetry", payload)
    batch = msg if isinstance(msg, list) else [msg]
    for m in batch:
        if m.formation != formation or m.robot != robot:
            raise WireError(f"telemetry names {m.formation}/{m.robot} on {formation}/{robot}'s "
                            "key")
    return batch


class Start(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The start signal of a run: its shared ``epoch`` (Unix time, s).

    Only its form is checked here; whether the epoch is near the receiver's wall clock is
    :func:`swarm.wire.bounds.epoch_problem`'s question.
    """

    formation: Name
    epoch: float


_start_decoder = msgspec.msgpack.Decoder(Start)


def decode_start(payload: bytes, formation: str) -> Start:
    """Decode and validate a :class:`Start` message."""
    msg = _form(_start_decoder, "start", payload)
    if not math.isfinite(msg.epoch):
        raise WireError(f"start with a non-finite epoch {msg.epoch!r}")
    if msg.formation != formation:
        raise WireError(f"start for formation {msg.formation!r}, not {formation!r}")
    return msg
