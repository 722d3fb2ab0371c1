"""Formation configs: TOML decoded into frozen msgspec Structs (DESIGN.md section 5).

Units: seconds, metres, radians, Hz. Entry points: :func:`load_config` (a file) and
:func:`parse_config` (text). Every problem raises :class:`ConfigError`, one line
``"<file>: <key path>: <what is wrong>"``; key paths are 0-based (``robots[0]`` is the first
``[[robots]]`` table). ``name`` and robot ``id`` go into Zenoh key expressions, so they are
restricted to ``[A-Za-z0-9_.-]+`` and ``[A-Za-z0-9_-]+``. Floats must be finite (NaN never;
``inf`` only for ``limits.v_max`` / ``limits.omega_max``).

Leaders: ``robot.profile()`` is the compiled :class:`~swarm.model.profile.LeaderProfile`
(cached); at load it is evaluated at every control tick of ``[0, duration]`` and must be finite.

Follower defaults: after loading, every follower has all five settings filled in; a missing
table means :data:`DEFAULT_CONTROLLER` (IOL, k = (2, 2)), :data:`DEFAULT_OBSERVER` (none: the
bearing is measured), :data:`DEFAULT_SENSOR` (noise-free range), :data:`DEFAULT_LIMITS`
(unbounded, curvature-preserving) and :data:`DEFAULT_LINK` (ideal, prediction on). Leaders keep
``None`` for all five (setting one on a leader is an error). ``l-l`` followers only take the
``iol`` controller and the ``none`` observer.
"""

from __future__ import annotations

import functools
import heapq
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

from swarm.config.errors import translate
from swarm.model.profile import LeaderProfile

__all__ = [
    "DEFAULT_CONTROLLER",
    "DEFAULT_LIMITS",
    "DEFAULT_LINK",
    "DEFAULT_OBSERVER",
    "DEFAULT_SENSOR",
    "EKF",
    "IOL",
    "LL",
    "LQR",
    "Config",
    "ConfigError",
    "Controller",
    "GilbertElliott",
    "LPhi",
    "Leader",
    "Limits",
    "Linearized",
    "Link",
    "Luenberger",
    "NoObserver",
    "Observer",
    "Robot",
    "Sensor",
    "load_config",
    "parse_config",
    "with_overrides",
    "with_robot",
]

Pos = Annotated[float, msgspec.Meta(gt=0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0)]
Prob = Annotated[float, msgspec.Meta(ge=0, le=1)]
Ident = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_-]+$")]


class ConfigError(ValueError):
    """A bad config; ``str()`` is one line ``"<file>: <key path>: <what is wrong>"``."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class _S(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    pass


class IOL(_S, tag_field="kind", tag="iol"):
    """Input-output linearization (Desai/Kumar); gains ``k = (k1, k2)``, 1/s, both > 0."""

    k: tuple[Pos, Pos] = (2.0, 2.0)


class Linearized(_S, tag_field="kind", tag="linearized"):
    """The paper's linearization-based law; gain schedule ``k1 = a cos g0``, ``a`` 1/s > 0."""

    a: Pos = 10.0


class LQR(_S, tag_field="kind", tag="lqr"):
    """Scheduled LQR on the linearized ``(A, B)``; diagonal weights ``q`` (state), ``r`` (input)."""

    q: tuple[Pos, Pos] = (400.0, 400.0)
    r: tuple[Pos, Pos] = (1.0, 0.01)
    discrete: bool = True


class NoObserver(_S, tag_field="kind", tag="none"):
    """No observer: the bearing ``phi`` is measured."""


class Luenberger(_S, tag_field="kind", tag="luenberger"):
    """The paper's Luenberger observer; ``h1`` 1/s > 0 (``h2 = omega1 / l_d``)."""

    h1: Pos = 10.0


class EKF(_S, tag_field="kind", tag="ekf"):
    """EKF on Eq. 3: process-noise densities ``q`` (m^2/s, rad^2/s, >= 0) and initial variances
    ``p0`` (m^2, rad^2, > 0) of ``(l, phi)``."""

    q: tuple[NonNeg, NonNeg] = (1e-5, 1e-5)
    p0: tuple[Pos, Pos] = (0.2, 1.0)


class Sensor(_S):
    """Range sensor; ``range_noise_var`` (m^2) of Gaussian noise drawn once per control step."""

    range_noise_var: NonNeg = 0.0


class Limits(_S):
    """Input bounds ``v_max`` (m/s), ``omega_max`` (rad/s), may be ``inf``; saturation mode;
    and the decelerations used to brake to a stop when leader data is stale or lost:
    ``brake_decel`` (m/s^2) and ``brake_alpha`` (rad/s^2)."""

    v_max: Pos = math.inf
    omega_max: Pos = math.inf
    saturation: Literal["curvature", "clip"] = "curvature"
    brake_decel: Pos = 2.0
    brake_alpha: Pos = 8.0


class GilbertElliott(_S):
    """Bursty loss: per-sample transition probabilities good->bad ``p_gb``, bad->good ``p_bg``,
    and the loss probability in each state."""

    p_gb: Prob
    p_bg: Prob
    loss_good: Prob = 0.0
    loss_bad: Prob = 1.0


class Link(_S):
    """The path leader data takes to this follower: ``latency``, ``jitter`` (s; jitter's
    distribution is swarm.net's), i.i.d. ``loss`` probability or a ``burst`` model (not both),
    whether to ``predict`` the leader forward to now, and ``stale_after`` (s) without data."""

    latency: NonNeg = 0.0
    jitter: NonNeg = 0.0
    loss: Prob = 0.0
    burst: GilbertElliott | None = None
    predict: bool = True
    stale_after: Pos = 0.5


class Leader(_S):
    """Leader profile: ``v`` (m/s) of ``t``, ``omega`` (rad/s) of ``t`` and ``v``; a number is a
    constant."""

    v: str | float
    omega: str | float = "0"

    def profile(self) -> LeaderProfile:
        """The compiled profile (cached)."""
        return _profile(str(self.v), str(self.omega))


class LPhi(_S, tag_field="scheme", tag="l-phi"):
    """Keep distance ``l`` (m, > 0) and bearing ``phi`` (rad) to robot ``leader``."""

    leader: str
    l: Pos
    phi: float


class LL(_S, tag_field="scheme", tag="l-l"):
    """Keep distances ``l = (l1, l2)`` (m, > 0) to the two robots ``leaders``."""

    leaders: tuple[str, str]
    l: tuple[Pos, Pos]


Controller = IOL | Linearized | LQR
Observer = NoObserver | Luenberger | EKF
_FOLLOWER_KEYS = ("controller", "observer", "sensor", "limits", "link")


class Robot(_S):
    """One robot: ``id`` (``[A-Za-z0-9_-]+``), initial ``pose = (x m, y m, theta rad)`` of its
    reference point, exactly one of ``leader`` / ``follow``, and follower settings."""

    id: Ident
    pose: tuple[float, float, float]
    leader: Leader | None = None
    follow: LPhi | LL | None = None
    controller: Controller | None = None
    observer: Observer | None = None
    sensor: Sensor | None = None
    limits: Limits | None = None
    link: Link | None = None

    @property
    def is_leader(self) -> bool:
        return self.leader is not None

    def profile(self) -> LeaderProfile:
        """The leader's compiled profile; ``ValueError`` for a follower."""
        if self.leader is None:
            raise ValueError(f"robot {self.id!r} is a follower, it has no profile")
        return self.leader.profile()


class Config(_S):
    """A formation: ``duration`` (s), control ``rate`` (Hz), offset ``d`` (m), RNG ``seed``."""

    name: Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_.-]+$")]
    duration: Pos
    rate: Pos
    d: Pos
    robots: Annotated[list[Robot], msgspec.Meta(min_length=1)]
    seed: Annotated[int, msgspec.Meta(ge=0)] = 0
    description: str = ""

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.rate

    def robot(self, id: str) -> Robot:
        """The robot with this id; ``KeyError`` if none."""
        for r in self.robots:
            if r.id == id:
                return r
        raise KeyError(id)

    def leaders_of(self, robot: Robot | str) -> list[str]:
        """Ids a robot follows: ``[]`` for a leader, 1 for l-phi, 2 for l-l (file order)."""
        robot = self.robot(robot) if isinstance(robot, str) else robot
        return _leaders(robot)

    def followers(self) -> list[Robot]:
        """Robots with a ``follow`` table, in file order."""
        return [r for r in self.robots if r.follow is not None]

    def topological_order(self) -> list[str]:
        """Ids with every leader before its followers; ties broken by file order."""
        index = {r.id: i for i, r in enumerate(self.robots)}
        pending = {r.id: len(_leaders(r)) for r in self.robots}
        ready = [i for i, r in enumerate(self.robots) if pending[r.id] == 0]
        heapq.heapify(ready)
        order: list[str] = []
        while ready:
            rid = self.robots[heapq.heappop(ready)].id
            order.append(rid)
            for r in self.robots:
                if rid in _leaders(r):
                    pending[r.id] -= 1
                    if pending[r.id] == 0:
                        heapq.heappush(ready, index[r.id])
        return order


DEFAULT_CONTROLLER = IOL()
DEFAULT_OBSERVER = NoObserver()
DEFAULT_SENSOR = Sensor()
DEFAULT_LIMITS = Limits()
DEFAULT_LINK = Link()
_DEFAULTS = dict(
    zip(
        _FOLLOWER_KEYS,
        (DEFAULT_CONTROLLER, DEFAULT_OBSERVER, DEFAULT_SENSOR, DEFAULT_LIMITS, DEFAULT_LINK),
        strict=True,
    )
)


@functools.lru_cache(maxsize=256)
def _profile(v: str, omega: str) -> LeaderProfile:
    return LeaderProfile(v, omega)


def _leaders(robot: Robot) -> list[str]:
    f = robot.follow
    return [] if f is None else [f.leader] if isinstance(f, LPhi) else list(f.leaders)


def load_config(path: str | Path) -> Config:
    """Read and validate the TOML config at ``path``; raises :class:`ConfigError`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    return parse_config(text, str(path))


def dumps(cfg: Config) -> str:
    """TOML text of ``cfg`` (``tomli-w``) that :func:`parse_config` reads back into ``cfg``.

    Unset optional tables are left out; each robot is a ``[[robots]]`` table with its own
    ``[robots.<table>]`` sub-tables, as configs are written by hand.
    """
    import tomli_w

    def drop_none(obj: Any) -> Any:
        if isinstance(obj, dict):
            return {k: drop_none(v) for k, v in obj.items() if v is not None}
        if isinstance(obj, list):
            return [drop_none(v) for v in obj]
        return obj

    data = drop_none(msgspec.to_builtins(cfg))
    robots = data.pop("robots")
    parts = [tomli_w.dumps(data)]
    for robot in robots:
        body = tomli_w.dumps(robot)
        # tomli-w writes a robot's sub-tables as [leader], [link.burst]: nest them in robots.
        body = re.sub(r"^\[(?!\[)", "[robots.", body, flags=re.M)
        parts.append("[[robots]]\n" + body)
    return "\n".join(parts)


def parse_config(text: str, source: str) -> Config:
    """Validate TOML ``text``; ``source`` names it in errors. Raises :class:`ConfigError`."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.match(r"(.*) \(at (line \d+, column \d+|end of document)\)$", str(exc))
        where, what = (m.group(2), m.group(1)) if m else ("syntax", str(exc))
        raise ConfigError(f"{source}: {where}: TOML syntax error: {what}") from None
    try:
        cfg = msgspec.convert(raw, Config)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{source}: {translate(str(exc), raw, Config)}") from None
    from swarm.config.checks import Bad, check

    try:
        return check(cfg)
    except Bad as bad:
        raise ConfigError(f"{source}: {bad.key}: {bad.what}") from None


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
    from swarm.config.checks import Bad, check

    try:
        return check(msgspec.structs.replace(cfg, **changes))
    except Bad as bad:
        raise ConfigError(f"overrides {changes}: {bad.key}: {bad.what}") from None


def with_robot(cfg: Config, robot_id: str, **changes: Any) -> Config:
    """``cfg`` with fields of robot ``robot_id`` replaced (e.g. ``controller=LQR()``), re-validated.

    Raises :class:`ConfigError` naming the robot when the result is not a valid config.
    """
    robots = [msgspec.structs.replace(r, **changes) if r.id == robot_id else r for r in cfg.robots]
    if not any(r.id == robot_id for r in cfg.robots):
        raise ConfigError(f"with_robot: no robot {robot_id!r}")
    from swarm.config.checks import Bad, check

    try:
        return check(msgspec.structs.replace(cfg, robots=robots))
    except Bad as bad:
        raise ConfigError(f"with_robot({robot_id!r}): {bad.key}: {bad.what}") from None
