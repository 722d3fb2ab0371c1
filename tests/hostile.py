"""Hostile payloads: what anyone who reaches the router can put on a formation's keys.

Every generator is seeded, so a failure names the payload that caused it. Kinds:

- real messages with bytes flipped, cut or appended;
- real messages with one field set to an extreme number (``-1e308``, ``1e12``, NaN, inf,
  subnormals, ``2**64 - 1``) or to a value of the wrong type;
- plausible-looking forgeries (the next sequence number, a shifted pose);
- structure that is not a message at all (lists, scalars, deep nesting, empty, random bytes,
  over-long strings and maps).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import msgspec
import numpy as np

from swarm.wire.messages import LinkStats, Start, State, Telemetry, encode

EXTREMES = [1e308, -1e308, 1e12, -1e12, 1e9 + 1, math.nan, math.inf, -math.inf, 5e-324, -0.0,
            2**63 - 1, 2**63, 2**64 - 1, -1, -(2**63)]
WRONG = ["x", "", [], [1, 2], {}, {"a": 1}, None, True, b"\x00\x01", "1e308", 1.5]


def _raw(msg: msgspec.Struct) -> dict:
    return msgspec.to_builtins(msg)


def _pack(obj: object) -> bytes:
    try:
        return msgspec.msgpack.encode(obj)
    except (OverflowError, TypeError):
        return b"\xcf" + b"\xff" * 8  # a uint64 of 2**64 - 1 on its own


def _mutate_bytes(rng: np.random.Generator, data: bytes) -> bytes:
    b = bytearray(data)
    how = rng.integers(4)
    if how == 0 and b:
        for _ in range(rng.integers(1, 5)):
            b[rng.integers(len(b))] ^= 1 << int(rng.integers(8))
    elif how == 1 and b:
        b = b[: rng.integers(len(b))]
    elif how == 2:
        b += rng.bytes(int(rng.integers(1, 64)))
    elif b:
        b[rng.integers(len(b))] = int(rng.integers(256))
    return bytes(b)


def _structure(rng: np.random.Generator) -> bytes:
    choice = rng.integers(8)
    if choice == 0:
        return b""
    if choice == 1:
        return rng.bytes(int(rng.integers(1, 200)))
    if choice == 2:
        return _pack([1, 2, 3])
    if choice == 3:
        return _pack(float(rng.choice([math.nan, 1e308, -1.0])))
    if choice == 4:
        deep: object = 0
        for _ in range(200):
            deep = [deep]
        return _pack(deep)
    if choice == 5:
        return _pack({"formation": "x" * 100_000, "robot": "r1"})
    if choice == 6:
        return rng.bytes(70_000)  # beyond the payload limit
    return _pack({f"k{i}": i for i in range(2000)})


def state_payloads(rng: np.random.Generator, base: State, n: int) -> Iterator[bytes]:
    """``n`` hostile payloads for the state key of ``base.robot``, derived from ``base``."""
    fields = list(State.__struct_fields__)
    for i in range(n):
        kind = i % 5
        real = msgspec.structs.replace(base, seq=base.seq + i)
        if kind == 0:
            yield _mutate_bytes(rng, encode(real))
        elif kind == 1:
            obj = _raw(real)
            obj[fields[rng.integers(2, len(fields))]] = EXTREMES[rng.integers(len(EXTREMES))]
            yield _pack(obj)
        elif kind == 2:
            obj = _raw(real)
            obj[fields[rng.integers(len(fields))]] = WRONG[rng.integers(len(WRONG))]
            yield _pack(obj)
        elif kind == 3:
            huge = [2**64 - 1, 2**63 - 1, 2**32, base.seq + 10**6, base.seq + 50]
            obj = _raw(real)
            obj["seq"] = huge[rng.integers(len(huge))]
            obj["t"] = float(rng.choice([base.t, base.t + 0.4, 1e12, -1e308, base.t - 100]))
            yield _pack(obj)
        else:
            yield _structure(rng)


def telemetry_payloads(rng: np.random.Generator, base: Telemetry, n: int) -> Iterator[bytes]:
    """``n`` hostile payloads for the telemetry key of ``base.robot``."""
    fields = list(Telemetry.__struct_fields__)
    for i in range(n):
        kind = i % 4
        if kind == 0:
            yield _mutate_bytes(rng, encode(base))
        elif kind == 1:
            obj = _raw(base)
            name = fields[rng.integers(2, len(fields))]
            obj[name] = (EXTREMES + WRONG)[rng.integers(len(EXTREMES) + len(WRONG))]
            yield _pack(obj)
        elif kind == 2:
            obj = _raw(base)
            obj["links"] = {f"r{j}": _raw(LinkStats(age=1e308)) for j in range(50)}
            obj["status"] = "s" * 10_000
            yield _pack(obj)
        else:
            yield _structure(rng)


def start_payloads(rng: np.random.Generator, formation: str, wall: float,
                   n: int) -> Iterator[bytes]:
    """``n`` hostile start signals for ``formation`` at wall-clock time ``wall`` (Unix s)."""
    epochs = [1e300, -1e300, math.nan, math.inf, wall + 3600.0, wall - 1e6, 0.0, wall + 60.0,
              wall - 60.0, 2.0**63, -1.0]
    for i in range(n):
        kind = i % 4
        if kind == 0:
            yield encode(Start(formation, epochs[rng.integers(len(epochs))]))
        elif kind == 1:
            yield _mutate_bytes(rng, encode(Start(formation, wall + 3600.0)))
        elif kind == 2:
            yield _pack({"formation": formation, "epoch": WRONG[rng.integers(len(WRONG))]})
        else:
            yield _structure(rng)
