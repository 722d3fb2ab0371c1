"""JSON Schemas (draft 2020-12) of the recording's MCAP channels.

Channels carry JSON (message encoding ``"json"``) with a ``"jsonschema"`` schema so that
Foxglove and other MCAP tools can read them:

- ``swarm.State`` on ``swarm/<formation>/<robot>/state``,
- ``swarm.Telemetry`` on ``swarm/<formation>/<robot>/telemetry``,
- ``swarm.Event`` on ``swarm/<formation>/events`` (recorder events: liveliness changes and
  payloads the recorder refused).

The State and Telemetry schemas are derived from the wire Structs with
:func:`msgspec.json.schema`, then made self-contained (every ``$ref`` inlined, no ``$defs``),
because not every MCAP viewer resolves references.
"""

from __future__ import annotations

import copy
import json
from typing import Any, Literal

import msgspec

from swarm.record.foxglove import SCHEMAS as FOXGLOVE_SCHEMAS
from swarm.wire.messages import State, Telemetry

DRAFT = "https://json-schema.org/draft/2020-12/schema"

STATE = "swarm.State"
TELEMETRY = "swarm.Telemetry"
EVENT = "swarm.Event"


class Event(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Something the recorder saw that is not a robot's message.

    ``t``: seconds since the run epoch at receipt; ``robot``: the robot concerned (``""`` if the
    key names none); ``event``: ``"alive"`` (liveliness token appeared), ``"gone"`` (token
    vanished), ``"rejected"`` (a payload refused; ``detail`` says why), ``"limited"``
    (payloads beyond their source's budget, not recorded) or ``"conflict"`` (different
    messages under one sequence number, all recorded). ``rejected``, ``limited`` and
    ``conflict`` are throttled: the first of a second with its reason, then
    ``"<n> more <refused|limited|kept> in <s> s: ..."`` counting the rest.
    """

    t: float
    robot: str
    event: Literal["alive", "gone", "rejected", "limited", "conflict"]
    detail: str


def _inline(node: Any, defs: dict[str, Any], stack: tuple[str, ...] = ()) -> Any:
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            name = ref[len("#/$defs/"):]
            if name in stack:
                raise ValueError(f"recursive schema {name!r} cannot be inlined")
            return _inline(defs[name], defs, (*stack, name))
        return {k: _inline(v, defs, stack) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, defs, stack) for v in node]
    return node


def struct_schema(struct: type[msgspec.Struct], name: str) -> dict[str, Any]:
    """A self-contained draft 2020-12 schema of ``struct`` titled ``name``."""
    raw = msgspec.json.schema(struct)
    defs = raw.get("$defs", {})
    root = _inline(raw, defs)
    root.pop("$defs", None)
    root = {"$schema": DRAFT, **root, "title": name}
    return root


STATE_SCHEMA: dict[str, Any] = struct_schema(State, STATE)
TELEMETRY_SCHEMA: dict[str, Any] = struct_schema(Telemetry, TELEMETRY)
EVENT_SCHEMA: dict[str, Any] = struct_schema(Event, EVENT)

SCHEMAS: dict[str, dict[str, Any]] = {
    STATE: STATE_SCHEMA,
    TELEMETRY: TELEMETRY_SCHEMA,
    EVENT: EVENT_SCHEMA,
    **FOXGLOVE_SCHEMAS,  # foxglove.FrameTransforms, foxglove.SceneUpdate (swarm.record.foxglove)
}


def schema(name: str) -> dict[str, Any]:
    """A copy of the schema called ``name`` (``KeyError`` if unknown)."""
    return copy.deepcopy(SCHEMAS[name])


def schema_bytes(name: str) -> bytes:
    """The schema called ``name`` as the UTF-8 JSON stored in the MCAP Schema record."""
    return json.dumps(SCHEMAS[name], separators=(",", ":"), sort_keys=True).encode()
