"""Wire messages: msgspec Structs, msgpack on the wire, validated on the way in.

Every robot publishes a :class:`State` each control tick; followers also publish
:class:`Telemetry`. Times are seconds since the run's shared epoch (``t``), positions in m,
angles in rad, velocities in m/s and rad/s.

Decoding is strict: a payload that does not decode into the schema, carries a non-finite
number, names another formation or robot than its key, or goes back in sequence raises
:class:`WireError` with the reason; callers count it and drop the sample.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec

Count = Annotated[int, msgspec.Meta(ge=0)]


class State(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A robot's state at one tick of its loop."""

    formation: str
    robot: str
    seq: Count
    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float


class LinkStats(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Statistics of the data path from one leader to this follower.

    ``received``: samples that arrived from the network; ``rejected``: payloads refused by
    validation; ``dropped``: lost by the injected impairment; ``delivered``: handed to the
    follower's loop; ``age``: age (s) of the newest delivered leader sample at this tick
    (injected delay and tick phase included), or ``None`` before the first one; ``latency``:
    network latency (s) of that sample, its receive time minus its stamp; ``seq``: that
    sample's sequence number (a change from one tick to the next marks a delivery).
    """

    received: Count = 0
    rejected: Count = 0
    dropped: Count = 0
    delivered: Count = 0
    age: float | None = None
    latency: float | None = None
    seq: int | None = None


class Telemetry(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What a follower perceived and decided at one tick, and how its loop and links fare.

    ``status`` is ``"ok"``, ``"waiting"`` (no leader data yet), ``"stale:<id>"`` or
    ``"lost:<id>"`` (braking), or a control-law status such as ``"near-singular"``.
    """

    formation: str
    robot: str
    seq: Count
    t: float
    status: str
    errors: tuple[float, float] | None
    estimate: tuple[float, float] | None
    command: tuple[float, float]
    applied: tuple[float, float]
    saturated: bool
    links: dict[str, LinkStats]
    loop_hz: float
    missed: Count


class WireError(ValueError):
    """A payload refused on the way in; ``str`` says why."""


_encoder = msgspec.msgpack.Encoder()
_state_decoder = msgspec.msgpack.Decoder(State)
_telemetry_decoder = msgspec.msgpack.Decoder(Telemetry)


def encode(msg: State | Telemetry) -> bytes:
    """msgpack bytes of a message."""
    return _encoder.encode(msg)


def _finite(msg: msgspec.Struct) -> bool:
    for name in msg.__struct_fields__:
        value = getattr(msg, name)
        if isinstance(value, float) and not math.isfinite(value):
            return False
        if isinstance(value, tuple) and not all(math.isfinite(x) for x in value):
            return False
        if isinstance(value, dict) and not all(_finite(v) for v in value.values()):
            return False
    return True


def _decode(decoder: msgspec.msgpack.Decoder, what: str, payload: bytes, formation: str,
            robot: str):
    try:
        msg = decoder.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise WireError(f"undecodable {what}: {exc}") from None
    if not _finite(msg):
        raise WireError(f"{what} carries a non-finite number")
    if msg.formation != formation or msg.robot != robot:
        raise WireError(f"{what} names {msg.formation}/{msg.robot} on {formation}/{robot}'s key")
    return msg


def decode_state(payload: bytes, formation: str, robot: str) -> State:
    """Decode and validate a :class:`State` published on ``robot``'s state key."""
    return _decode(_state_decoder, "state", payload, formation, robot)


def decode_telemetry(payload: bytes, formation: str, robot: str) -> Telemetry:
    """Decode and validate a :class:`Telemetry` published on ``robot``'s telemetry key."""
    return _decode(_telemetry_decoder, "telemetry", payload, formation, robot)


class SequenceGuard:
    """Refuses samples that do not advance a sender's sequence number (replays, reordering)."""

    def __init__(self) -> None:
        self.last: int | None = None

    def admit(self, seq: int) -> bool:
        """True if ``seq`` is newer than every sequence admitted so far."""
        if self.last is not None and seq <= self.last:
            return False
        self.last = seq
        return True


class Start(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The start signal of a run: its shared ``epoch`` (Unix time, s)."""

    formation: str
    epoch: float


_start_decoder = msgspec.msgpack.Decoder(Start)


def decode_start(payload: bytes, formation: str) -> Start:
    """Decode and validate a :class:`Start` message."""
    try:
        msg = _start_decoder.decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise WireError(f"undecodable start: {exc}") from None
    if not math.isfinite(msg.epoch) or msg.formation != formation:
        raise WireError("start message for another formation or with a non-finite epoch")
    return msg
