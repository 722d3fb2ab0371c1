"""Is a config given to ``swarm analyze --config`` the recording's formation?

The **identity** of a formation is its name, its robot ids and each robot's role (leader, or
follower of which leaders with which scheme): a config that differs in any of them describes
another formation, and metrics against it would be meaningless, so that is an error. Anything
else (gains, targets, links, sensors, duration, rate...) may differ: the recording is
analysed against the given config, with a note listing the differences.
"""

from __future__ import annotations

from typing import Any

import msgspec

from swarm import config as cfg

MAX_LISTED = 8  # differences listed in a note


def _role(r: cfg.Robot, config: cfg.Config) -> str:
    if r.follow is None:
        return "leader"
    return f"follower of {', '.join(config.leaders_of(r))} ({r.follow.relation.scheme})"


def _who(config: cfg.Config) -> str:
    return f"formation {config.name!r} (robots {', '.join(r.id for r in config.robots)})"


def identity_problem(given: cfg.Config, given_name: str, recorded: cfg.Config | None,
                     formation: str | None, robots: list[str], path: str) -> str | None:
    """A one-line error if ``given`` is not the recording's formation, else ``None``.

    ``recorded`` is the recording's own config (``None`` if it holds none); then the
    recording's ``formation`` name and the ``robots`` with data stand for it.
    """
    if recorded is None:
        extra = sorted(set(robots) - {r.id for r in given.robots})
        if (formation is not None and formation != given.name) or extra:
            where = f"formation {formation!r}" if formation else "a formation"
            return (f"{given_name} is {_who(given)}, but {path} recorded {where} "
                    f"(robots {', '.join(robots) or 'none'}): not this recording's config")
        return None
    if given.name != recorded.name or {r.id for r in given.robots} != {
            r.id for r in recorded.robots}:
        return (f"{given_name} is {_who(given)}, but {path} recorded {_who(recorded)}: "
                    "not this recording's config")
    theirs = {r.id: _role(r, recorded) for r in recorded.robots}
    for r in given.robots:
        mine = _role(r, given)
        if mine != theirs[r.id]:
            return (f"{given_name} makes {r.id} a {mine}, but in {path} it is a "
                    f"{theirs[r.id]}: not this recording's config")
    return None


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 24 else text[:21] + "..."


def _diff(a: Any, b: Any, path: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            _diff(a.get(k), b.get(k), f"{path}.{k}" if path else str(k), out)
    elif a != b:
        scalar = (int, float, str, type(None))
        simple = all(isinstance(x, scalar) or (isinstance(x, (tuple, list)) and all(
            isinstance(y, scalar) for y in x)) for x in (a, b))
        out.append(f"{path} (recorded {_short(a)}, given {_short(b)})" if simple else path)


def differences(recorded: cfg.Config, given: cfg.Config) -> list[str]:
    """Dotted paths (``duration``, ``robots.r2.link.latency``...) where ``given`` differs."""
    def plain(c: cfg.Config) -> dict:
        d = msgspec.to_builtins(c)
        d["robots"] = {r["id"]: r for r in d["robots"]}
        return d

    out: list[str] = []
    _diff(plain(recorded), plain(given), "", out)
    return out


def difference_note(given_name: str, recorded: cfg.Config, given: cfg.Config) -> str | None:
    """The note for an analysis against ``given`` (``None`` if it equals ``recorded``)."""
    diff = differences(recorded, given)
    if not diff:
        return None
    shown = ", ".join(diff[:MAX_LISTED]) + (f", ... ({len(diff)} in all)"
                                            if len(diff) > MAX_LISTED else "")
    return f"analysed against {given_name}, which differs from the recorded config in: {shown}"
