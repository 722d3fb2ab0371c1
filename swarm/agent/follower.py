"""One control tick of a follower: sense, estimate, control, saturate.

The robot process, the simulator and the batch simulator all call :meth:`LPhiFollower.tick` or
:meth:`LLFollower.tick` once per control period; nothing else decides a follower's inputs. In
the batch simulator every number is an array over runs (``xp = numpy``), the range noise comes
from :class:`swarm.sim.streams.NormalStreams`, and ``active`` says which runs' brains run at
this tick (the others are braking; their estimator and gain state stay untouched).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm.control.ll import LL, LeaderLink
from swarm.control.saturation import saturate
from swarm.estimation.base import BearingEstimator
from swarm.model.angles import wrap
from swarm.model.geometry import l_phi, range_and_direction, theta12
from swarm.model.pair import Relative, Target
from swarm.model.unicycle import Pose
from swarm.model.xp import SCALAR, Namespace
from swarm.wire.status import Status

__all__ = ["EXACT_FLOOR", "MIN_RANGE", "NO_LIMITS", "Command", "LLFollower", "LPhiFollower",
           "LeaderView", "Limits", "Noise"]

MIN_RANGE = 0.05  # m: smallest noisy range a follower acts on (see swarm.estimation.ekf)
EXACT_FLOOR = 1e-6  # m: a noise-free range is the truth down to this


class LeaderView(NamedTuple):
    """A leader as a follower sees it at a tick: pose (m, m, rad), inputs (m/s, rad/s)."""

    pose: Pose
    v: float
    w: float


class Limits(NamedTuple):
    """Input limits: ``v_max`` (m/s), ``w_max`` (rad/s), and the saturation mode."""

    v_max: float = math.inf
    w_max: float = math.inf
    mode: str = "curvature"


class Command(NamedTuple):
    """What a follower decided at one tick, with what it believed.

    Attributes
    ----------
    v, w : float
        Applied (saturated) inputs, m/s and rad/s.
    v_cmd, w_cmd : float
        Inputs the law asked for before saturation.
    saturated : bool
        Whether a limit was active.
    errors : (float, float)
        Perceived formation errors: ``(l - l_d, wrap(phi - phi_d))`` for ``l-phi`` (m, rad) or
        ``(l13 - l13_d, l23 - l23_d)`` for ``l-l`` (m, m), from measurements or estimates.
    estimate : (float, float) or None
        Estimated ``(l, phi)`` when an observer runs.
    status : Status
        ``ok``, or why the command is degraded (e.g. ``near-singular``).
    innovation : (float, float or None) or None
        The observer's range innovation (m) and its NIS at this tick (see
        :mod:`swarm.estimation.base`), when an observer runs.
    """

    v: float
    w: float
    v_cmd: float
    w_cmd: float
    saturated: bool
    errors: tuple[float, float]
    estimate: tuple[float, float] | None
    status: Status
    innovation: tuple[float, float | None] | None = None


NO_LIMITS = Limits()


class Noise:
    """Standard normals from one generator, drawn only when asked (``take``)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def draw(self, take: bool) -> float:
        return float(self.rng.standard_normal()) if take else 0.0


class LPhiFollower:
    """An ``l-phi`` follower's brain.

    Parameters
    ----------
    law : callable
        ``law(Relative, Target) -> (v, w)``: IOL, Linearized or LQR.
    target : Target
        Desired ``(l_d, phi_d)``.
    estimator : BearingEstimator or None
        Bearing estimator; ``None`` when the bearing is measured.
    range_noise_std : float
        Standard deviation of the range measurement, m; one draw per tick from ``rng``.
    limits : Limits
        Input limits.
    rng : numpy.random.Generator
        Noise source (seeded by the caller for determinism).
    xp : namespace
        :data:`~swarm.model.xp.SCALAR` for floats, :mod:`numpy` for arrays over runs (then
        ``noise`` replaces ``rng``).
    noise : object, optional
        Anything with ``draw(take) -> normal`` (default: :class:`Noise` of ``rng``).
    """

    def __init__(
        self,
        law,
        target: Target,
        estimator: BearingEstimator | None = None,
        range_noise_std: float = 0.0,
        limits: Limits = NO_LIMITS,
        rng: np.random.Generator | None = None,
        xp: Namespace = SCALAR,
        noise=None,
    ) -> None:
        self.law, self.target, self.estimator = law, target, estimator
        self.noise_std, self.limits, self.xp = range_noise_std, limits, xp
        self.noisy = range_noise_std > 0
        self.any_noisy = bool(xp.any(self.noisy))  # else no draw, no noise arithmetic
        self.noise = noise or Noise(rng if rng is not None else np.random.default_rng(0))

    def tick(self, own: Pose, leader: LeaderView, active=True) -> Command:
        """Inputs for this control period from the follower's pose and its view of the leader."""
        xp = self.xp
        l, phi = l_phi(leader.pose, own, xp)
        th12 = theta12(leader.pose, own, xp)
        # A noisy range can come out below zero, which no sensor reports and which would
        # reflect the EKF's state: floor it where a noisy reading is no longer informative.
        # A noise-free range is the truth, kept off the laws' 1 / l singularity.
        if self.any_noisy:
            n = self.noise.draw(xp.logical_and(active, self.noisy))
            z = xp.where(self.noisy, xp.maximum(l + self.noise_std * n, MIN_RANGE),
                         xp.maximum(l, EXACT_FLOOR))
        else:
            z = xp.maximum(l, EXACT_FLOOR)
        estimate = None
        if self.estimator is not None:
            l, phi = estimate = self.estimator.update(z, th12, leader.v, leader.w, active)
        else:
            l = z
        rel = Relative(l, phi, th12, leader.v, leader.w)
        v_cmd, w_cmd = self.law(rel, self.target, active)
        v, w, sat = saturate(v_cmd, w_cmd, *self.limits, xp=xp)
        if self.estimator is not None:
            self.estimator.applied(v, w, active)
        finite = xp.logical_and(xp.isfinite(v_cmd), xp.isfinite(w_cmd))
        # One status for all runs in the common case (a string array per tick costs more
        # than the law).
        status = Status.OK if xp.all(finite) else xp.where(finite, Status.OK,
                                                           Status.NON_FINITE_COMMAND)
        errors = (l - self.target.l, wrap(phi - self.target.phi, xp))
        innovation = None if self.estimator is None else self.estimator.innovation
        return Command(v, w, v_cmd, w_cmd, sat, errors, estimate, status, innovation)


class LLFollower:
    """An ``l-l`` follower's brain: keeps distances ``targets = (l13_d, l23_d)`` (m)."""

    def __init__(
        self,
        law: LL,
        targets: tuple[float, float],
        range_noise_std: float = 0.0,
        limits: Limits = NO_LIMITS,
        rng: np.random.Generator | None = None,
        xp: Namespace = SCALAR,
        noise=None,
    ) -> None:
        self.law, self.targets = law, targets
        self.noise_std, self.limits, self.xp = range_noise_std, limits, xp
        self.noisy = range_noise_std > 0
        self.any_noisy = bool(xp.any(self.noisy))  # else no draw, no noise arithmetic
        self.noise = noise or Noise(rng if rng is not None else np.random.default_rng(0))

    def _link(self, own: Pose, leader: LeaderView, active) -> LeaderLink:
        """Distance, bearing and ``gamma = theta12 + phi`` to one leader (Eq. 2). The law
        uses the two angles only through their cosines and sines, so they are not wrapped;
        ``gamma`` is ``pi - theta_own + eps``, the leader's heading cancelling."""
        xp = self.xp
        l, eps = range_and_direction(leader.pose, own, xp)
        if self.any_noisy:
            l = l + self.noise_std * self.noise.draw(xp.logical_and(active, self.noisy))
        return LeaderLink(l, (math.pi - leader.pose[2]) + eps, (math.pi - own[2]) + eps,
                          leader.v, leader.w)

    def tick(self, own: Pose, leaders: tuple[LeaderView, LeaderView], active=True) -> Command:
        """Inputs for this control period from the follower's pose and its two leaders."""
        xp = self.xp
        a, b = self._link(own, leaders[0], active), self._link(own, leaders[1], active)
        v_cmd, w_cmd, near = self.law.solve(a, b, *self.targets)
        v, w, sat = saturate(v_cmd, w_cmd, *self.limits, xp=xp)
        errors = (a.l - self.targets[0], b.l - self.targets[1])
        status = Status.OK if not xp.any(near) else xp.where(near, Status.NEAR_SINGULAR,
                                                             Status.OK)
        return Command(v, w, v_cmd, w_cmd, sat, errors, None, status)
