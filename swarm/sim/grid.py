"""Parameter grids: ``PATH=VALUES`` axes, and configs with those values set.

A path is a dotted config key (``rate``, ``robots.r2.link.latency``); ``robots.<id>`` picks a
robot by its id and a number picks an element of an array (``robots.r2.pose.1``). Values are
set on the config's plain data (:func:`msgspec.to_builtins`) and the result goes through
:func:`swarm.config.from_builtins`, so the config schema judges every value exactly as it
judges a file. A table the config does not hold yet (``robots.r2.link.burst``, or ``link`` of a
config decoded without defaults) is created. Setting a tag (``controller.kind``,
``follow.scheme``) to another value resets its table to that kind's defaults; set its gains with
further axes (``--set robots.r2.controller.kind=lqr --set robots.r2.controller.q=[9,9]``).

Grid order: the product of the axes in the order given, the last axis varying fastest.
"""

from __future__ import annotations

import difflib
import itertools
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import msgspec

from swarm import config as cfg

__all__ = ["GridError", "Axis", "Grid", "parse_axis", "parse_values", "with_values", "make_grid"]

Value = bool | int | float | str | list | dict
TAGS = ("kind", "scheme")  # the tag fields of the schema's tagged tables
RESERVED = {"seed": "seeds are set with --seeds (the config's seed onward)",
            "robots": "set a value of one robot: robots.<id>.KEY"}
_RANGE = re.compile(r"^([^:,\[\]{}\"']+):([^:,\[\]{}\"']+):([^:,\[\]{}\"']+)$")


class GridError(ValueError):
    """A bad axis or value; ``str()`` is one line that names the path and the value."""


@dataclass(frozen=True)
class Axis:
    """One swept config value: its dotted ``path`` and the ``values`` it takes, in order."""

    path: str
    values: tuple[Value, ...]


@dataclass(frozen=True)
class Grid:
    """The cells of a sweep: each cell's values (``{path: value}``) and its validated config."""

    axes: tuple[Axis, ...]
    cells: tuple[dict[str, Value], ...]
    configs: tuple[cfg.Config, ...]


def parse_axis(text: str) -> Axis:
    """``PATH=VALUES`` as an :class:`Axis`; raises :class:`GridError`.

    ``VALUES`` is a comma-separated list (``0,0.05,0.1``; ``iol,lqr``; ``[2,2],[4,4]``) or the
    inclusive range ``start:stop:count`` (``0:0.2:9``). Each value is read as a TOML value, so
    ``1`` stays an int, ``1.0`` is a float, ``true`` a bool, ``[1, 2]`` an array, and a word
    that is no TOML value (``lqr``, ``l-phi``) a string.
    """
    path, eq, values = text.partition("=")
    path = path.strip()
    if not eq or not path:
        raise GridError(f"--set {text!r}: expected PATH=VALUES (e.g. rate=50,100)")
    if any(not seg for seg in path.split(".")):
        raise GridError(f"--set {text!r}: {path!r} has an empty key")
    if path in RESERVED:
        raise GridError(f"--set {path}: {RESERVED[path]}")
    try:
        return Axis(path, parse_values(values))
    except GridError as exc:
        raise GridError(f"--set {path}: {exc}") from None


def parse_values(text: str) -> tuple[Value, ...]:
    """The values of ``a,b,c`` or ``start:stop:count`` (see :func:`parse_axis`)."""
    m = _RANGE.match(text.strip())
    values = _range(*m.groups()) if m else tuple(_value(v) for v in _split(text))
    seen: list[Value] = []
    for v in values:
        if v in seen:
            raise GridError(f"value {v!r} is given twice")
        seen.append(v)
    return values


def _range(start: str, stop: str, count: str) -> tuple[Value, ...]:
    a, b, n = _value(start), _value(stop), _value(count)
    # Written out (not all(...) over both) so that the checker narrows a and b to numbers.
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, int | float) \
            or not isinstance(b, int | float):
        raise GridError(f"range {start}:{stop}:{count}: start and stop must be numbers")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise GridError(f"range {start}:{stop}:{count}: count must be an integer >= 1")
    if n == 1:
        return (a,)
    # Integer ends on an integer step stay integers (robot counts, seeds of a study).
    if isinstance(a, int) and isinstance(b, int) and (b - a) % (n - 1) == 0:
        return tuple(a + i * (b - a) // (n - 1) for i in range(n))
    # 12 significant digits: 0:0.2:9 gives 0.025, not 0.025000000000000001.
    return tuple(float(f"{a + i * (b - a) / (n - 1):.12g}") for i in range(n))


def _split(text: str) -> list[str]:
    """Split on commas outside brackets, braces, parentheses and quotes."""
    parts: list[str] = []
    cur: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return parts


def _value(text: str) -> Value:
    text = text.strip()
    if not text:
        raise GridError("empty value")
    try:
        v = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a kind, a scheme, an expression of t
    return v if isinstance(v, Value) else text  # TOML dates and times: keep the text


def with_values(config: cfg.Config, params: Mapping[str, Value]) -> cfg.Config:
    """``config`` with each ``path: value`` of ``params`` set, in order, and validated.

    Raises :class:`GridError` naming the path (unknown robot or key, a value where a table
    should be) or the values the config schema refuses (its message names the key).
    """
    data = _lists(msgspec.to_builtins(config))
    fresh: set[int] = set()  # tables made here: the schema, not their keys, says what they take
    for path, value in params.items():
        _set(data, path, value, fresh)
    source = "--set " + ", ".join(f"{p}={_show(v)}" for p, v in params.items())
    try:
        return cfg.from_builtins(data, source)
    except cfg.ConfigError as exc:
        raise GridError(str(exc)) from None


def make_grid(config: cfg.Config, axes: Sequence[Axis]) -> Grid:
    """Every cell of the product of ``axes`` with its config, all validated before any run.

    Raises :class:`GridError` for a repeated path or the first cell the config refuses.
    """
    paths = [a.path for a in axes]
    for p in paths:
        if paths.count(p) > 1:
            raise GridError(f"--set {p}: given twice; list all its values in one --set")
    cells = tuple(dict(zip(paths, combo, strict=True))
                  for combo in itertools.product(*(a.values for a in axes)))
    return Grid(tuple(axes), cells, tuple(with_values(config, c) for c in cells))


def _set(data: dict, path: str, value: Value, fresh: set[int]) -> None:
    segs = path.split(".")
    node: Any = data
    for i, seg in enumerate(segs[:-1]):
        node = _child(node, seg, ".".join(segs[:i]), path, fresh)
    where = ".".join(segs[:-1])
    key = _key(node, segs[-1], where, path, fresh)
    if _is_robots(node):
        raise GridError(f"--set {path}: names a robot; set one of its keys ({path}.KEY)")
    if isinstance(node, dict) and key in TAGS and node.get(key) != value:
        node.clear()  # another kind: its own defaults, not the old kind's gains
        fresh.add(id(node))
    node[key] = value


def _child(node: Any, seg: str, where: str, path: str, fresh: set[int]) -> Any:
    """The table or array under ``node[seg]``, made empty if the config has none there."""
    key = _key(node, seg, where, path, fresh)
    if _is_robots(node):
        return next(r for r in node if r["id"] == seg)
    if isinstance(node, dict) and node.get(key) is None:  # a table not given: make it
        node[key] = {}
        fresh.add(id(node[key]))
    return node[key]


def _key(node: Any, seg: str, where: str, path: str, fresh: set[int]) -> Any:
    """``seg`` as a key of ``node`` (a table, the robots, an array); :class:`GridError` if not."""
    if _is_robots(node):
        ids = [r["id"] for r in node]
        if seg not in ids:
            raise GridError(f"--set {path}: no robot {seg!r}{_hint(seg, ids, 'robots')}")
        return seg
    if isinstance(node, list):
        if not (seg.isdigit() and int(seg) < len(node)):
            raise GridError(f"--set {path}: {where} is an array of {len(node)}; "
                            f"{seg!r} is not an index 0..{len(node) - 1}")
        return int(seg)
    if not isinstance(node, dict):
        raise GridError(f"--set {path}: {where} is {_show(node)}, not a table")
    if seg not in node and id(node) not in fresh:
        raise GridError(f"--set {path}: unknown key {seg!r}{_hint(seg, node)}")
    return seg


def _is_robots(node: Any) -> bool:
    return isinstance(node, list) and bool(node) and all(
        isinstance(x, dict) and "id" in x for x in node)


def _hint(seg: str, keys: Any, what: str = "keys") -> str:
    keys = list(keys)
    close = difflib.get_close_matches(seg, keys, n=1)
    near = f"; did you mean {close[0]!r}?" if close else ""
    return f" ({what}: {', '.join(map(str, keys))}{near})"


def _lists(obj: Any) -> Any:
    """Builtins with tuples as lists, so array elements can be set in place."""
    if isinstance(obj, dict):
        return {k: _lists(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_lists(v) for v in obj]
    return obj


def _show(v: Any) -> str:
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, str):
        return v
    return repr(v) if not isinstance(v, list) else "[" + ", ".join(map(_show, v)) + "]"
