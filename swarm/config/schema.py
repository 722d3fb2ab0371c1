"""The config schema: frozen msgspec Structs, their constraints and the follower defaults.

Units: seconds, metres, radians, Hz. msgspec checks every constraint written here while it
decodes, and reports it with its key path (``$.robots[1].follow``): field types and bounds
(floats are finite unless a field says otherwise), and in ``__post_init__`` what one table can
say about itself (a robot is a leader or a follower, an ``l-l`` follower's two leaders differ,
a link has ``loss`` or ``burst``). What needs several robots or the whole formation is in
:mod:`swarm.config.checks`. ``__post_init__`` also runs when a Struct is built in code, so
those rules hold there too; they raise ``ValueError`` with the user's wording (msgspec passes
it on), never a text starting like msgspec's own (``Expected``, ``Invalid``, ``Object``).

Defaults: a field's default is written once, on the field. :data:`FOLLOWER_DEFAULTS` is the
one table of what a follower gets for a settings table it leaves out.
"""

from __future__ import annotations

import functools
import heapq
import math
import sys
from collections.abc import Mapping
from types import MappingProxyType
from typing import Annotated, Literal

import msgspec

from swarm.model.formation import Relation
from swarm.model.profile import LeaderProfile

FLOAT_MAX = sys.float_info.max
# NaN fails every bound and +-inf fails these, so msgspec itself rejects non-finite floats.
Finite = Annotated[float, msgspec.Meta(ge=-FLOAT_MAX, le=FLOAT_MAX)]
Pos = Annotated[float, msgspec.Meta(gt=0, le=FLOAT_MAX)]
PosOrInf = Annotated[float, msgspec.Meta(gt=0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0, le=FLOAT_MAX)]
Prob = Annotated[float, msgspec.Meta(ge=0, le=1)]
Ident = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_-]+$")]
Name = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_.-]+$")]

MIN_TARGET = 0.1  # m: twice the smallest range a follower acts on (agent.follower.MIN_RANGE)


class Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """A config table: unknown keys are errors; immutable once decoded."""


class IOL(Table, tag_field="kind", tag="iol", frozen=True):
    """Input-output linearization (Desai/Kumar); gains ``k = (k1, k2)``, 1/s, both > 0."""

    k: tuple[Pos, Pos] = (2.0, 2.0)


class Linearized(Table, tag_field="kind", tag="linearized", frozen=True):
    """The paper's linearization-based law; gain schedule ``k1 = a cos g0``, ``a`` 1/s > 0."""

    a: Pos = 10.0


class LQR(Table, tag_field="kind", tag="lqr", frozen=True):
    """Scheduled LQR on the linearized ``(A, B)``; diagonal weights ``q`` (state), ``r`` (input)."""

    q: tuple[Pos, Pos] = (400.0, 400.0)
    r: tuple[Pos, Pos] = (1.0, 0.01)
    discrete: bool = True


class NoObserver(Table, tag_field="kind", tag="none", frozen=True):
    """No observer: the bearing ``phi`` is measured."""


class Luenberger(Table, tag_field="kind", tag="luenberger", frozen=True):
    """The paper's Luenberger observer; ``h1`` 1/s > 0 (``h2 = omega1 / l_d``)."""

    h1: Pos = 10.0


class EKF(Table, tag_field="kind", tag="ekf", frozen=True):
    """EKF on Eq. 3: process-noise densities ``q`` (m^2/s, rad^2/s, >= 0) and initial variances
    ``p0`` (m^2, rad^2, > 0) of ``(l, phi)``."""

    q: tuple[NonNeg, NonNeg] = (1e-5, 1e-5)
    p0: tuple[Pos, Pos] = (0.2, 1.0)


class Sensor(Table, frozen=True):
    """Range sensor; ``range_noise_var`` (m^2) of Gaussian noise drawn once per control step."""

    range_noise_var: NonNeg = 0.0


class Limits(Table, frozen=True):
    """Input bounds ``v_max`` (m/s), ``omega_max`` (rad/s), may be ``inf``; saturation mode;
    and the decelerations used to brake to a stop when leader data is stale or lost:
    ``brake_decel`` (m/s^2) and ``brake_alpha`` (rad/s^2)."""

    v_max: PosOrInf = math.inf
    omega_max: PosOrInf = math.inf
    saturation: Literal["curvature", "clip"] = "curvature"
    brake_decel: Pos = 2.0
    brake_alpha: Pos = 8.0


class GilbertElliott(Table, frozen=True):
    """Bursty loss: per-sample transition probabilities good->bad ``p_gb``, bad->good ``p_bg``,
    and the loss probability in each state."""

    p_gb: Prob
    p_bg: Prob
    loss_good: Prob = 0.0
    loss_bad: Prob = 1.0


class Link(Table, frozen=True):
    """The path leader data takes to this follower: ``latency``, ``jitter`` (s; jitter's
    distribution is swarm.net's), i.i.d. ``loss`` probability or a ``burst`` model (not both),
    whether to ``predict`` the leader forward to now, and ``stale_after`` (s) without data."""

    latency: NonNeg = 0.0
    jitter: NonNeg = 0.0
    loss: Prob = 0.0
    burst: GilbertElliott | None = None
    predict: bool = True
    stale_after: Pos = 0.5

    def __post_init__(self) -> None:
        if self.burst is not None and self.loss != 0:
            raise ValueError(f"set either loss ({self.loss:g}) or burst, not both")


class Plant(Table, frozen=True):
    """How this robot's body departs from the model every law and estimator assumes (for
    model-mismatch studies; any robot, leader or follower): each input it applies is scaled,
    ``scale = (s_v, s_w)`` (wheel slip as a scale error on ``v`` and ``omega``), and
    perturbed by white noise of standard deviations ``noise = (m/s, rad/s)``, drawn once per
    control tick. The simulators move the robot with those inputs; the robot itself, its
    estimator and its followers know only the inputs it commanded."""

    scale: tuple[Pos, Pos] = (1.0, 1.0)
    noise: tuple[NonNeg, NonNeg] = (0.0, 0.0)


class Leader(Table, frozen=True):
    """Leader profile: ``v`` (m/s) of ``t``, ``omega`` (rad/s) of ``t`` and ``v``; a number is a
    constant."""

    v: str | Finite
    omega: str | Finite = "0"

    def profile(self) -> LeaderProfile:
        """The compiled profile (cached)."""
        return _profile(str(self.v), str(self.omega))


def _check_targets(targets: tuple[float, ...], keys: tuple[str, ...]) -> None:
    for key, l_d in zip(keys, targets, strict=True):
        if l_d < MIN_TARGET:
            raise ValueError(f"target distance {key} = {l_d:g} m is below {MIN_TARGET:g} m, "
                             "closer than a follower can measure and act on")


class LPhi(Table, tag_field="scheme", tag="l-phi", frozen=True):
    """Keep distance ``l`` (m, >= :data:`MIN_TARGET`) and bearing ``phi`` (rad) to robot
    ``leader``."""

    leader: str
    l: Pos
    phi: Finite

    @property
    def leader_ids(self) -> tuple[str]:
        return (self.leader,)

    @property
    def relation(self) -> Relation:
        """This table as the formation's :class:`~swarm.model.formation.Relation`."""
        return Relation("l-phi", (self.leader,), (self.l, self.phi))

    def __post_init__(self) -> None:
        _check_targets((self.l,), ("l",))


class LL(Table, tag_field="scheme", tag="l-l", frozen=True):
    """Keep distances ``l = (l1, l2)`` (m, >= :data:`MIN_TARGET`) to the two different robots
    ``leaders``."""

    leaders: tuple[str, str]
    l: tuple[Pos, Pos]

    @property
    def leader_ids(self) -> tuple[str, str]:
        return self.leaders

    @property
    def relation(self) -> Relation:
        """This table as the formation's :class:`~swarm.model.formation.Relation`."""
        return Relation("l-l", self.leaders, self.l)

    def __post_init__(self) -> None:
        if self.leaders[0] == self.leaders[1]:
            raise ValueError(f"the two leaders must differ, got {self.leaders[0]!r} twice")
        _check_targets(self.l, ("l[0]", "l[1]"))


Controller = IOL | Linearized | LQR
Observer = NoObserver | Luenberger | EKF


class Robot(Table, frozen=True):
    """One robot: ``id`` (``[A-Za-z0-9_-]+``), initial ``pose = (x m, y m, theta rad)`` of its
    reference point, exactly one of ``leader`` / ``follow``, and, for a follower only, the
    settings tables of :data:`FOLLOWER_DEFAULTS`."""

    id: Ident
    pose: tuple[Finite, Finite, Finite]
    leader: Leader | None = None
    follow: LPhi | LL | None = None
    controller: Controller | None = None
    observer: Observer | None = None
    sensor: Sensor | None = None
    limits: Limits | None = None
    link: Link | None = None
    plant: Plant | None = None

    def __post_init__(self) -> None:
        if (self.leader is None) == (self.follow is None):
            has = "both [robots.leader] and" if self.leader else "neither [robots.leader] nor"
            raise ValueError(f"has {has} [robots.follow]; exactly one is needed")
        if self.leader is not None:
            for key in FOLLOWER_DEFAULTS:
                if getattr(self, key) is not None:
                    raise ValueError(f"{key} is a follower setting; a leader takes none")

    @property
    def leader_ids(self) -> tuple[str, ...]:
        """Ids this robot follows: none for a leader, 1 for l-phi, 2 for l-l (file order)."""
        return () if self.follow is None else self.follow.leader_ids

    @property
    def relation(self) -> Relation | None:
        """What this robot keeps to its leaders (:mod:`swarm.model.formation`); ``None`` for a
        leader."""
        return None if self.follow is None else self.follow.relation

    def profile(self) -> LeaderProfile:
        """The leader's compiled profile; ``ValueError`` for a follower."""
        if self.leader is None:
            raise ValueError(f"robot {self.id!r} is a follower, it has no profile")
        return self.leader.profile()


PHASE_STEP = 0.002  # s: why this much, see swarm.agent.phase
TELEMETRY_BATCH_MAX = 50  # ticks per telemetry message (swarm.wire.messages.MAX_BATCH)


class Config(Table, frozen=True):
    """A formation: ``duration`` (s), control ``rate`` (Hz), offset ``d`` (m), RNG ``seed``,
    and ``phase_step`` (s, >= 0): how long after its leaders a follower ticks within the
    period (:mod:`swarm.agent.phase`; capped at half a period). The default, 2 ms, lets a
    leader's state reach its follower in the same period in a distributed run; 0 puts every
    robot on one grid: in the simulator, a follower then acts on its leaders' state of the
    same instant (the paper's setting), in a distributed run on their previous tick.
    ``telemetry_batch`` (1 to 50 ticks): a robot process publishes its telemetry every this
    many ticks, each message a list of those ticks' telemetry (1: every tick, one message);
    every tick is still recorded, fewer, larger messages cross the network."""

    name: Name
    duration: Pos
    rate: Pos
    d: Pos
    robots: Annotated[list[Robot], msgspec.Meta(min_length=1)]
    seed: Annotated[int, msgspec.Meta(ge=0)] = 0
    description: str = ""
    phase_step: NonNeg = PHASE_STEP
    telemetry_batch: Annotated[int, msgspec.Meta(ge=1, le=TELEMETRY_BATCH_MAX)] = 1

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
        return list(robot.leader_ids)

    def followers(self) -> list[Robot]:
        """Robots with a ``follow`` table, in file order."""
        return [r for r in self.robots if r.follow is not None]

    def topological_order(self) -> list[str]:
        """Ids with every leader before its followers; ties broken by file order."""
        index = {r.id: i for i, r in enumerate(self.robots)}
        pending = {r.id: len(r.leader_ids) for r in self.robots}
        ready = [i for i, r in enumerate(self.robots) if pending[r.id] == 0]
        heapq.heapify(ready)
        order: list[str] = []
        while ready:
            rid = self.robots[heapq.heappop(ready)].id
            order.append(rid)
            for r in self.robots:
                if rid in r.leader_ids:
                    pending[r.id] -= 1
                    if pending[r.id] == 0:
                        heapq.heappush(ready, index[r.id])
        return order


DEFAULT_CONTROLLER: Controller = IOL()  # k = (2, 2)
DEFAULT_OBSERVER: Observer = NoObserver()  # the bearing is measured
DEFAULT_SENSOR = Sensor()  # noise-free range
DEFAULT_LIMITS = Limits()  # unbounded, curvature-preserving
DEFAULT_LINK = Link()  # ideal, prediction on
FOLLOWER_DEFAULTS: Mapping[str, Table] = MappingProxyType({
    "controller": DEFAULT_CONTROLLER, "observer": DEFAULT_OBSERVER, "sensor": DEFAULT_SENSOR,
    "limits": DEFAULT_LIMITS, "link": DEFAULT_LINK,
})


@functools.lru_cache(maxsize=256)
def _profile(v: str, omega: str) -> LeaderProfile:
    return LeaderProfile(v, omega)
