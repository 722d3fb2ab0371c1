"""Turn msgspec's validation messages into the config's one-line ``key: what`` form.

msgspec reports ``"Expected `float` > 0.0 - at `$.robots[1].controller.a`"``; users are better
served by ``"robots[1].controller.a: expected float > 0, got 'abc'"``, with the allowed keys
listed for an unknown one. This walks the annotated Struct types along the key path to say
what was expected, which msgspec's message leaves terse.
"""

from __future__ import annotations

import re
import types
import typing
from typing import Annotated, Any, Literal, Union

import msgspec


def translate(message: str, raw: Any, root: Any) -> str:
    msg, _, where = message.partition(" - at `")
    segs: list = [
        int(x[1:-1]) if x[0] == "[" else x
        for x in re.findall(r"\[\d+\]|[^.\[\]]+", where.rstrip("`").removeprefix("$"))
    ]
    tp, got = _type_at(segs, raw, root), _value_at(segs, raw)
    m = re.match(r"Object (contains unknown|missing required) field `(.+)`$", msg)
    if m:
        key = _key(segs + [m.group(2)])
        if m.group(1).startswith("missing"):
            return f"{key}: missing required key" + _typo_hint(m.group(2), segs, raw, tp)
        tp = _split(tp)[0]
        allowed = [tp.__struct_config__.tag_field] if _tag_field(tp) else []
        allowed += getattr(tp, "__struct_fields__", ())
        return f"{key}: unknown key (allowed: {', '.join(allowed) or 'none'})"
    expected = _describe(tp) if tp is not None else None
    if expected is None or got is _MISSING:
        return f"{_key(segs)}: {msg[:1].lower()}{msg[1:].replace('`', '')}"
    return f"{_key(segs)}: expected {expected}, got {_show(got)}"


_MISSING = object()


def _typo_hint(missing: str, segs: list, raw: Any, tp: Any) -> str:
    """`` (unknown key `knd` here: a typo?)`` when the table holds keys its type does not know.

    msgspec checks a tagged table's tag (``kind``, ``scheme``) before its other keys, so a
    misspelt tag is reported as missing; naming the stray key points at the real mistake.
    """
    table = _value_at(segs, raw)
    if not isinstance(table, dict):
        return ""
    known = {missing}
    for member in _split(tp)[2] or (tp,):
        known |= set(getattr(member, "__struct_fields__", ()))
        config = getattr(member, "__struct_config__", None)
        if config is not None and config.tag_field:
            known.add(config.tag_field)
    stray = sorted(k for k in table if k not in known)
    if not stray:
        return ""
    return f" (unknown key {', '.join(f'`{k}`' for k in stray)} here: a typo?)"


def _key(segs: list) -> str:
    return "".join(f"[{s}]" if isinstance(s, int) else f".{s}" for s in segs).lstrip(".") or "$"


def _value_at(segs: list, raw: Any) -> Any:
    for s in segs:
        try:
            raw = raw[s]
        except (KeyError, IndexError, TypeError):
            return _MISSING
    return raw


def _split(tp: Any) -> tuple[Any, list, tuple]:
    """``(base type, msgspec.Meta list, union members without None)`` of an annotation."""
    meta: list = []
    while typing.get_origin(tp) is Annotated:
        tp, *extra = typing.get_args(tp)
        meta += extra
    members = (
        tuple(a for a in typing.get_args(tp) if a is not type(None))
        if typing.get_origin(tp) in (Union, types.UnionType)
        else (tp,)
    )
    return (members[0] if len(members) == 1 else tp), meta, members


def _tag_field(tp: Any) -> str | None:
    if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
        return tp.__struct_config__.tag_field
    return None


def _type_at(segs: list, raw: Any, root: Any) -> Any:
    """The annotation at a key path; tagged unions resolve by the raw tag (None if unknown)."""
    tp: Any = root
    for s in [*segs, None]:
        base, _, members = _split(tp)
        if len(members) > 1 and all(_tag_field(c) for c in members):
            field = members[0].__struct_config__.tag_field
            if s == field:
                return Literal[tuple(c.__struct_config__.tag for c in members)]
            tag = raw.get(field) if isinstance(raw, dict) else None
            base = tp = next((c for c in members if c.__struct_config__.tag == tag), tp)
        if s is None:
            return tp
        if isinstance(s, int):
            args = typing.get_args(base)
            tp = args[min(s, len(args) - 1)] if args else None
        elif isinstance(base, type) and issubclass(base, msgspec.Struct):
            tp = {f.name: f.type for f in msgspec.structs.fields(base)}.get(s)
        else:
            return None
        raw = _value_at([s], raw)
    return tp


def _describe(tp: Any) -> str | None:
    """Human wording of an annotation, e.g. ``float > 0`` or ``one of 'a', 'b'``."""
    base, meta, members = _split(tp)
    if len(members) > 1:
        parts = ["a table" if _tag_field(c) else _describe(c) for c in members]
        return None if None in parts else " or ".join(dict.fromkeys(parts))
    origin, args = typing.get_origin(base), typing.get_args(base)
    names = {float: "float", int: "int", str: "string", bool: "boolean"}
    if isinstance(base, type) and issubclass(base, msgspec.Struct):
        return "a table"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (list, tuple):
        inner = _describe(args[0]) if args else None
        text = f"an array of {len(args)} " if origin is tuple else "an array of "
        text += (
            "tables"
            if inner in (None, "a table")
            else f"{inner}s"
            if " " not in inner
            else f"({inner})"
        )
    elif base in names:
        text = names[base]
    else:
        return None
    for m in meta:
        lo = f"> {m.gt:g}" if m.gt is not None else f">= {m.ge:g}" if m.ge is not None else ""
        text += (
            f" in [{m.ge:g}, {m.le:g}]"
            if m.ge is not None and m.le is not None
            else (f" {lo}" if lo else "")
        )
        text += f" matching {m.pattern.strip('^$')}" if m.pattern else ""
    return text


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
