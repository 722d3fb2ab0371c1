"""Config errors, and msgspec's validation messages in the config's ``key: what`` form.

msgspec says where a value is wrong (``$.robots[1].controller.a``) and, tersely, why:
``Expected `float`, got `str```. It does not say the value it got, the bounds of a field whose
type was wrong, the keys a table allows, the values a tag or an enum allows, nor which stray key
of a table is the misspelt tag it reports as missing. :func:`translate` adds those from
msgspec's own description of the schema (:mod:`msgspec.inspect`) and the decoded TOML. Other
messages, those of the schema's ``__post_init__`` checks, are already in the user's words and
keep them.
"""

from __future__ import annotations

import math
import re
import sys
from typing import Any

import msgspec
import msgspec.inspect as mi


class ConfigError(ValueError):
    """A bad config; ``str()`` is one line ``"<file>: <key path>: <what is wrong>"``."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


_MISSING = object()
_FLOAT_MAX = sys.float_info.max  # a bound this wide only says "finite" (schema.Finite)


def translate(error: msgspec.ValidationError, raw: Any, root: type) -> str:
    """``"<key path>: <what is wrong>"`` for msgspec's ``error`` decoding ``raw`` into ``root``."""
    text, _, where = str(error).partition(" - at `$")
    segs: list[str | int] = [
        int(index) if index else name
        for index, name in re.findall(r"\[(\d+)\]|\.([^.\[`]+)", where)
    ]
    key = "".join(f"[{s}]" if isinstance(s, int) else f".{s}" for s in segs).lstrip(".") or "$"
    node, value = _walk(mi.type_info(root), raw, segs)
    m = re.match(r"Object (contains unknown|missing required) field `(.+)`$", text)
    if m:
        field = m.group(2)
        key = f"{key}.{field}" if segs else field
        if m.group(1) == "missing required":
            return f"{key}: missing required key{_typo_hint(field, node, value)}"
        node = _choose(node, value)
        allowed = [node.tag_field] if isinstance(node, mi.StructType) and node.tag_field else []
        allowed += [f.encode_name for f in getattr(node, "fields", ())]
        return f"{key}: unknown key (allowed: {', '.join(allowed) or 'none'})"
    if text.startswith(("Expected ", "Invalid ")):
        expected = None if node is None or value is _MISSING else _describe(node, value)
        if expected is None:
            return f"{key}: {text[:1].lower()}{text[1:].replace('`', '')}"
        return f"{key}: expected {expected}, got {_show(value)}"
    return f"{key}: {text}"


def _members(node: mi.Type) -> tuple[mi.Type, ...]:
    """The types a node may be, ``None`` left out."""
    types = node.types if isinstance(node, mi.UnionType) else (node,)
    return tuple(t for t in types if not isinstance(t, mi.NoneType))


def _tagged(node: mi.Type) -> tuple[mi.StructType, ...]:
    """The members of a tagged union (``kind``, ``scheme``), else ``()``."""
    members = _members(node)
    if members and all(isinstance(t, mi.StructType) and t.tag_field for t in members):
        return members  # type: ignore[return-value]
    return ()


def _choose(node: mi.Type, value: Any) -> mi.Type:
    """The member of a union that ``value`` is: by its tag, or the only one besides ``None``."""
    tagged = _tagged(node)
    if tagged and isinstance(value, dict):
        for t in tagged:
            if value.get(t.tag_field) == t.tag:
                return t
    members = _members(node)
    return members[0] if len(members) == 1 else node


def _walk(node: mi.Type, raw: Any, segs: list[str | int]) -> tuple[mi.Type | None, Any]:
    """The schema node and the raw value at a key path (``None`` / ``_MISSING`` if unknown)."""
    for s in segs:
        tagged = _tagged(node)
        node = _choose(node, raw)
        if tagged and s == tagged[0].tag_field:
            node = mi.LiteralType(tuple(t.tag for t in tagged))
        elif isinstance(node, mi.StructType):
            node = next((f.type for f in node.fields if f.encode_name == s), None)
        elif isinstance(node, mi.TupleType) and isinstance(s, int) and s < len(node.item_types):
            node = node.item_types[s]
        elif isinstance(node, mi.ListType):
            node = node.item_type
        else:
            node = None
        try:
            raw = raw[s]
        except (KeyError, IndexError, TypeError):
            raw = _MISSING
        if node is None:
            return None, raw
    return node, raw


def _typo_hint(missing: str, node: mi.Type | None, table: Any) -> str:
    """`` (unknown key `knd` here: a typo?)`` when the table holds keys its type does not know.

    msgspec checks a tagged table's tag (``kind``, ``scheme``) before its other keys, so a
    misspelt tag is reported as missing; naming the stray key points at the real mistake.
    """
    if node is None or not isinstance(table, dict):
        return ""
    known = {missing}
    for t in _members(node):
        if isinstance(t, mi.StructType):
            known |= {f.encode_name for f in t.fields} | {t.tag_field} - {None}
    stray = sorted(k for k in table if k not in known)
    if not stray:
        return ""
    return f" (unknown key {', '.join(f'`{k}`' for k in stray)} here: a typo?)"


def _describe(node: mi.Type, value: Any = None, plural: bool = False) -> str | None:
    """Human wording of a schema node, e.g. ``float > 0`` or ``one of 'a', 'b'``.

    ``finite`` is said only when ``value`` is a non-finite float, where it is what is wrong.
    """
    members = _members(node)
    if len(members) > 1:
        parts = ["a table" if isinstance(t, mi.StructType) else _describe(t, value)
                 for t in members]
        return None if None in parts else " or ".join(dict.fromkeys(parts))
    node = members[0]
    if isinstance(node, mi.StructType):
        return "tables" if plural else "a table"
    if isinstance(node, mi.LiteralType):
        return "one of " + ", ".join(repr(v) for v in node.values)
    if isinstance(node, (mi.ListType, mi.TupleType)):
        items = node.item_types if isinstance(node, mi.TupleType) else (node.item_type,)
        inner = _describe(items[0], plural=True)
        if inner is None:
            return None
        count = f"{len(items)} " if isinstance(node, mi.TupleType) else ""
        least = getattr(node, "min_length", None)
        at_least = f" (at least {least})" if least else ""
        return f"an array of {count}{inner}{at_least}"
    words = {mi.FloatType: "float", mi.IntType: "int", mi.StrType: "string", mi.BoolType: "boolean"}
    word = words.get(type(node))
    if word is None:
        return None
    text = word + ("s" if plural else "")
    if isinstance(node, (mi.FloatType, mi.IntType)):
        ge = None if node.ge == -_FLOAT_MAX else node.ge
        le = None if node.le == _FLOAT_MAX else node.le
        if isinstance(value, float) and not math.isfinite(value):
            text = "finite " + text
        if ge is not None and le is not None:
            text += f" in [{ge:g}, {le:g}]"
        else:
            bounds = [(">", node.gt), (">=", ge), ("<", node.lt), ("<=", le)]
            text += "".join(f" {op} {b:g}" for op, b in bounds if b is not None)
    if isinstance(node, mi.StrType) and node.pattern:
        text += f" matching {node.pattern.strip('^$')}"
    return text


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
