"""Formation configs: TOML decoded into frozen msgspec Structs (docs/design.md section 5).

Units: seconds, metres, radians, Hz. Entry points: :func:`load_config` (a file),
:func:`parse_config` (TOML text) and :func:`from_builtins` (the same data as plain dicts and
lists); all three validate the same way. Every problem raises :class:`ConfigError`, one line
``"<file>: <key path>: <what is wrong>"``; key paths are 0-based (``robots[0]`` is the first
``[[robots]]`` table). ``name`` and robot ``id`` go into Zenoh key expressions, so they are
restricted to ``[A-Za-z0-9_.-]+`` and ``[A-Za-z0-9_-]+``. Floats must be finite (NaN never;
``inf`` only for ``limits.v_max`` / ``limits.omega_max``).

Leaders: ``robot.profile()`` is the compiled :class:`~swarm.model.profile.LeaderProfile`
(cached); at load it is evaluated at every control tick of ``[0, duration]`` and must be finite.

Follower defaults: after loading, every follower has all five settings tables filled in from
:data:`FOLLOWER_DEFAULTS`: :data:`DEFAULT_CONTROLLER` (IOL, k = (2, 2)),
:data:`DEFAULT_OBSERVER` (none: the bearing is measured), :data:`DEFAULT_SENSOR` (noise-free
range), :data:`DEFAULT_LIMITS` (unbounded, curvature-preserving) and :data:`DEFAULT_LINK`
(ideal, prediction on). Leaders keep ``None`` for all five (setting one on a leader is an
error). ``l-l`` followers only take the ``iol`` controller and the ``none`` observer.

Modules: :mod:`~swarm.config.schema` (the Structs, the checks of one table, the defaults),
:mod:`~swarm.config.checks` (checks across robots), :mod:`~swarm.config.errors`
(:class:`ConfigError`, msgspec's messages in the user's words); this one reads and writes.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import msgspec

from swarm.config.checks import Invalid, check
from swarm.config.errors import ConfigError, translate
from swarm.config.schema import (
    DEFAULT_CONTROLLER,
    DEFAULT_LIMITS,
    DEFAULT_LINK,
    DEFAULT_OBSERVER,
    DEFAULT_SENSOR,
    EKF,
    FOLLOWER_DEFAULTS,
    IOL,
    LL,
    LQR,
    MIN_TARGET,
    PHASE_STEP,
    Config,
    Controller,
    GilbertElliott,
    Leader,
    Limits,
    Linearized,
    Link,
    LPhi,
    Luenberger,
    NoObserver,
    Observer,
    Plant,
    Robot,
    Sensor,
    Table,
)

__all__ = [
    "DEFAULT_CONTROLLER",
    "DEFAULT_LIMITS",
    "DEFAULT_LINK",
    "DEFAULT_OBSERVER",
    "DEFAULT_SENSOR",
    "EKF",
    "FOLLOWER_DEFAULTS",
    "IOL",
    "LL",
    "LQR",
    "MIN_TARGET",
    "PHASE_STEP",
    "Config",
    "ConfigError",
    "Controller",
    "GilbertElliott",
    "LPhi",
    "Leader",
    "Limits",
    "Linearized",
    "Link",
    "Plant",
    "Luenberger",
    "NoObserver",
    "Observer",
    "Robot",
    "Sensor",
    "Table",
    "dumps",
    "from_builtins",
    "load_config",
    "parse_config",
    "with_overrides",
    "with_robot",
]


def load_config(path: str | Path) -> Config:
    """Read and validate the TOML config at ``path``; raises :class:`ConfigError`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    return parse_config(text, str(path))


def parse_config(text: str, source: str) -> Config:
    """Validate TOML ``text``; ``source`` names it in errors. Raises :class:`ConfigError`."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.match(r"(.*) \(at (line \d+, column \d+|end of document)\)$", str(exc))
        where, what = (m.group(2), m.group(1)) if m else ("syntax", str(exc))
        raise ConfigError(f"{source}: {where}: TOML syntax error: {what}") from None
    return from_builtins(raw, source)


def from_builtins(data: Mapping[str, Any], source: str) -> Config:
    """Validate a config given as plain data (dicts, lists, str, int, float, bool: what
    :mod:`tomllib` gives and :func:`msgspec.to_builtins` makes); ``source`` names it in errors.

    Raises :class:`ConfigError`.
    """
    try:
        cfg = msgspec.convert(data, Config)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{source}: {translate(exc, data, Config)}") from None
    try:
        return check(cfg)
    except Invalid as bad:
        raise ConfigError(f"{source}: {bad}") from None


def dumps(cfg: Config) -> str:
    """TOML text of ``cfg`` (``tomli-w``) that :func:`parse_config` reads back into ``cfg``.

    Unset optional tables are left out; each robot is a ``[[robots]]`` table with its own
    ``[robots.<table>]`` sub-tables, as configs are written by hand.
    """
    import tomli_w  # only writers need it

    def drop_none(obj: Any) -> Any:  # TOML has no null: an unset table is an absent one
        if isinstance(obj, dict):
            return {k: drop_none(v) for k, v in obj.items() if v is not None}
        if isinstance(obj, list):
            return [drop_none(v) for v in obj]
        return obj

    return tomli_w.dumps(drop_none(msgspec.to_builtins(cfg)))


def with_overrides(
    cfg: Config,
    duration: float | None = None,
    rate: float | None = None,
    seed: int | None = None,
) -> Config:
    """``cfg`` with command-line overrides of ``duration`` (s), ``rate`` (Hz) and ``seed``.

    Raises :class:`ConfigError` naming the option when a value is out of range.
    """
    changes: dict[str, Any] = {}
    for flag, key, value, ok in (
        ("--duration", "duration", duration, lambda x: math.isfinite(x) and x > 0),
        ("--rate", "rate", rate, lambda x: math.isfinite(x) and x > 0),
        ("--seed", "seed", seed, lambda x: x >= 0),
    ):
        if value is None:
            continue
        if not ok(value):
            raise ConfigError(
                f"{flag}: must be {'>= 0' if key == 'seed' else 'finite and > 0'}, got {value!r}"
            )
        changes[key] = value
    if not changes:
        return cfg
    if changes.keys() == {"seed"} and type(seed) is int and seed < 2**63:
        # Nothing a config is checked for depends on its seed: a Monte Carlo's thousands of
        # copies need not each evaluate its leader's profile again.
        return msgspec.structs.replace(cfg, seed=seed)
    return from_builtins({**msgspec.to_builtins(cfg), **changes}, f"overrides {changes}")


def with_robot(cfg: Config, robot_id: str, **changes: Any) -> Config:
    """``cfg`` with fields of robot ``robot_id`` replaced (e.g. ``controller=LQR()``), re-validated.

    Raises :class:`ConfigError` naming the robot when the result is not a valid config.
    """
    if not any(r.id == robot_id for r in cfg.robots):
        raise ConfigError(f"with_robot: no robot {robot_id!r}")
    data = msgspec.to_builtins(cfg)
    new = msgspec.to_builtins(changes)
    data["robots"] = [{**r, **new} if r["id"] == robot_id else r for r in data["robots"]]
    return from_builtins(data, f"with_robot({robot_id!r})")
