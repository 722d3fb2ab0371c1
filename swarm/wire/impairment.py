"""Emulated network impairment of one directed leader -> follower link.

The robot's loop hands every leader sample it takes in to :meth:`Impairment.offer`, at the
sample's arrival time (the router's stamp: :mod:`swarm.node.intake`), which decides whether the
sample is lost and, if not, schedules its delivery ``delay`` seconds after that arrival. The
loop then calls :meth:`Impairment.due` once per tick and gets the samples whose delivery time
has come. Both methods are thread-safe and never block on anything but a short lock.

Models
------
Loss (per offered sample, before any delay is drawn):

* :class:`Bernoulli` -- i.i.d. loss with probability ``p``.
* :class:`GilbertElliott` -- a two-state (good / bad) Markov chain advanced once per offered
  sample; see the class for the exact order of the transition and the loss draw.

Delay (per sample that is not lost)::

    delay = max(0, latency + jitter * Z),   Z ~ N(0, 1)

``latency`` (s) is the mean one-way delay and ``jitter`` (s) the standard deviation of a
Gaussian perturbation of it, clipped at zero (a draw below zero becomes zero, so
``P(delay == 0) = Phi(-latency / jitter)``; negligible when ``latency >> jitter``). Every sample
gets an independent delay, so jitter *can reorder samples*, as Linux ``netem`` does with its
default time-ordered queue. :meth:`Impairment.due` returns samples in delivery-time order, not
in offer order; consumers must use the samples' own stamps / sequence numbers.

Time
----
``now`` is whatever clock the caller uses (``time.monotonic()``, simulated time, ...), in
seconds; ``offer`` and ``due`` of one :class:`Impairment` must use the same clock.

Repeatability
-------------
All randomness comes from the :class:`numpy.random.Generator` passed in. The same generator
state and the same sequence of ``offer`` / ``due`` calls (with the same ``now`` values) give the
same losses and delivery times. A link built from one stream (:meth:`Impairment.from_link`)
splits it in two (:func:`split`): per offered sample the loss stream gives the loss model's
draws (Bernoulli: one uniform; Gilbert-Elliott: two uniforms, transition then loss), and the
jitter stream one standard normal if the sample is not lost and ``jitter > 0``. A zero-jitter,
loss-free link consumes no random numbers at all. Because neither stream's draws depend on
the other's, :func:`schedule` draws a whole run's at once and gives the same delivery times.
:func:`link_rng` gives each directed link its own independent stream.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from swarm.wire.loss import Bernoulli, GilbertElliott, LossModel

if TYPE_CHECKING:
    from swarm.config import Link

__all__ = [
    "DEFAULT_MAX_PENDING",
    "LINK_RNG_TAG",
    "Bernoulli",
    "GilbertElliott",
    "Impairment",
    "ImpairmentStats",
    "LossModel",
    "link_rng",
]

DEFAULT_MAX_PENDING = 10_000
"""Default bound on the number of samples waiting for delivery in one :class:`Impairment`."""

LINK_RNG_TAG = 0x11AC
"""Last word of the :class:`numpy.random.SeedSequence` entropy of :func:`link_rng`; it keeps
link streams apart from other streams seeded with ``[seed, index, ...]``."""


def _nonneg(name: str, value: float) -> float:
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return value


def link_rng(seed: int, robot_index: int, leader_index: int) -> np.random.Generator:
    """The random stream of the directed link ``leader -> robot``.

    Parameters
    ----------
    seed : int
        The run's seed (``Config.seed``), >= 0.
    robot_index : int
        Index (>= 0) of the receiving robot (the follower) in the config's robot list.
    leader_index : int
        Position (>= 0) of the sending robot (the leader) among the follower's leaders (0 for
        an ``l-phi`` follower's one, 0 and 1 for an ``l-l`` follower's two).

    Returns
    -------
    numpy.random.Generator
        ``default_rng(SeedSequence([seed, robot_index, leader_index, LINK_RNG_TAG]))``: every
        directed link gets its own stream, statistically independent of the others and of
        streams seeded ``[seed, index]`` (e.g. the sensors'), and the same for every run with
        the same seed.
    """
    words = (seed, robot_index, leader_index)
    if any(int(w) != w or w < 0 for w in words):
        raise ValueError(f"seed and indices must be integers >= 0, got {words!r}")
    entropy = [int(seed), int(robot_index), int(leader_index), LINK_RNG_TAG]
    return np.random.default_rng(np.random.SeedSequence(entropy))


def split(rng: np.random.Generator) -> tuple[np.random.Generator, np.random.Generator]:
    """A link's stream as two independent ones: ``(loss, jitter)`` (``Generator.spawn``)."""
    loss, jitter = rng.spawn(2)
    return loss, jitter


def loss_model(link: Link, rng: np.random.Generator) -> LossModel | None:
    """The loss process of ``[robots.link]``: ``burst`` set -> :class:`GilbertElliott`; else
    ``loss > 0`` -> :class:`Bernoulli`; else none."""
    from swarm.config import Link  # pure module; imported here to keep this one light

    if not isinstance(link, Link):
        raise TypeError(f"expected swarm.config.Link, got {type(link).__name__}")
    if link.burst is not None:  # a Link cannot hold both (swarm.config.schema.Link)
        b = link.burst
        return GilbertElliott(b.p_gb, b.p_bg, b.loss_good, b.loss_bad, rng)
    if link.loss > 0:
        return Bernoulli(link.loss, rng)
    return None


def delay(latency, jitter, z):
    """One sample's delay (s): ``max(0, latency + jitter z)`` for a standard normal ``z``;
    floats or arrays."""
    return np.maximum(0.0, latency + jitter * z) if isinstance(z, np.ndarray) else \
        max(0.0, latency + jitter * z)


def schedule(link: Link, rng: np.random.Generator, sent: np.ndarray) -> np.ndarray:
    """Delivery times (s; ``inf`` for a lost sample) of samples offered at times ``sent``.

    Exactly what an :class:`Impairment` built by :meth:`Impairment.from_link` from the same
    ``rng`` does with ``offer`` at those times: the same loss draws and the same jitter
    draws, in the same order (the queue bound aside, which realistic rates never reach). The
    batch simulator schedules a whole run's samples on each link with it.
    """
    loss_rng, jitter_rng = split(rng)
    model = loss_model(link, loss_rng)
    n = len(sent)
    lost = np.zeros(n, dtype=bool) if model is None else model.lost_many(n)
    at = np.full(n, np.inf)
    kept = ~lost
    if link.jitter == 0.0:
        at[kept] = sent[kept] + float(link.latency)
    else:
        z = jitter_rng.standard_normal(int(kept.sum()))
        at[kept] = sent[kept] + delay(float(link.latency), float(link.jitter), z)
    return at


class ImpairmentStats(NamedTuple):
    """A consistent snapshot of an :class:`Impairment`'s counters (numbers of samples).

    ``offered == dropped + delivered + pending`` always holds; ``overflow`` is the part of
    ``dropped`` refused because the queue was full.
    """

    offered: int
    dropped: int
    delivered: int
    pending: int
    overflow: int


class Impairment:
    """Loss and delay of one directed link, as a thread-safe delivery queue.

    ``offer`` (network thread) applies the loss model and schedules each surviving sample at
    ``now + delay`` with ``delay = max(0, latency + jitter * N(0, 1))`` (s); ``due`` (control
    thread) pops the samples whose delivery time is ``<= now``. See the module docstring for the
    models, reordering, and the order in which random numbers are drawn.

    Parameters
    ----------
    latency : float
        Mean one-way delay (s), >= 0.
    jitter : float
        Standard deviation (s), >= 0, of the Gaussian delay perturbation; the delay is clipped
        at zero. Independent per sample, so samples can be reordered.
    loss_model : LossModel or None
        Loss process consulted once per offered sample (under the lock); ``None`` = no loss.
    rng : numpy.random.Generator
        Source of the jitter draws (it may be the generator the loss model uses too).
    max_pending : int
        Bound on the queue. A sample that survives the loss model while ``max_pending`` samples
        are already waiting is refused: ``offer`` returns ``False`` and the sample counts in
        ``dropped`` and ``overflow``. Refusing the newest keeps the already scheduled delivery
        times intact; at realistic rates the bound is never reached.

    Attributes
    ----------
    offered, dropped, delivered, overflow : int
        Counters (samples) since construction; ``pending`` is the queue length. Use
        :meth:`stats` for a consistent snapshot of all of them.
    """

    def __init__(
        self,
        latency: float,
        jitter: float,
        loss_model: LossModel | None,
        rng: np.random.Generator,
        max_pending: int = DEFAULT_MAX_PENDING,
    ) -> None:
        self.latency = _nonneg("latency", latency)
        self.jitter = _nonneg("jitter", jitter)
        if int(max_pending) != max_pending or max_pending < 1:
            raise ValueError(f"max_pending must be an integer >= 1, got {max_pending!r}")
        self.max_pending = int(max_pending)
        self.loss_model = loss_model
        self.rng = rng
        self._lock = threading.Lock()
        self._heap: list[tuple[float, int, Any]] = []
        self._seq = itertools.count()  # tie-break: equal delivery times keep offer order
        self.offered = 0
        self.dropped = 0
        self.delivered = 0
        self.overflow = 0

    @classmethod
    def from_link(
        cls, link: Link, rng: np.random.Generator, max_pending: int = DEFAULT_MAX_PENDING,
    ) -> Impairment:
        """The impairment described by a follower's ``[robots.link]``.

        ``link.burst`` set -> :class:`GilbertElliott`; else ``link.loss > 0`` ->
        :class:`Bernoulli`; else no loss model. ``link.predict`` and ``link.stale_after`` are the
        receiver's business and are ignored here. The ideal link (all zero, no burst) delivers
        every sample at the ``now`` it was offered and draws no random numbers.

        Parameters
        ----------
        link : swarm.config.Link
            The link settings (latency and jitter in s).
        rng : numpy.random.Generator
            The link's stream, e.g. from :func:`link_rng`. It is split (:func:`split`) into a
            loss stream and a jitter stream, so the draws of each do not depend on the other
            and :func:`schedule` can draw a whole run's at once.
        max_pending : int
            See :class:`Impairment`.
        """
        loss_rng, jitter_rng = split(rng)
        model = loss_model(link, loss_rng)  # first: it checks that link is a Link
        return cls(link.latency, link.jitter, model, jitter_rng, max_pending=max_pending)

    @property
    def pending(self) -> int:
        """Number of samples scheduled and not yet returned by :meth:`due`."""
        with self._lock:
            return len(self._heap)

    def stats(self) -> ImpairmentStats:
        """All counters, read atomically."""
        with self._lock:
            return ImpairmentStats(
                self.offered, self.dropped, self.delivered, len(self._heap), self.overflow,
            )

    def _delay(self) -> float:
        if self.jitter == 0.0:
            return self.latency
        return delay(self.latency, self.jitter, float(self.rng.standard_normal()))

    def offer(self, item: Any, now: float) -> bool:
        """Offer a sample that arrived at ``now`` (s); never blocks beyond a short lock.

        Returns
        -------
        bool
            ``False`` if the sample is lost (loss model) or refused (queue full); ``True`` if it
            is scheduled for delivery at ``now + delay``.
        """
        with self._lock:
            self.offered += 1
            if self.loss_model is not None and self.loss_model.lost():
                self.dropped += 1
                return False
            if len(self._heap) >= self.max_pending:
                self.dropped += 1
                self.overflow += 1
                return False
            at = now + self._delay()
            heapq.heappush(self._heap, (at, next(self._seq), item))
            return True

    def due(self, now: float) -> list:
        """Remove and return the samples whose delivery time is ``<= now`` (s).

        Returns
        -------
        list
            The items, ordered by delivery time (offer order among equal times); empty if none
            is due.
        """
        out = []
        with self._lock:
            heap = self._heap
            while heap and heap[0][0] <= now:
                out.append(heapq.heappop(heap)[2])
            self.delivered += len(out)
        return out

    def due_timed(self, now: float) -> list[tuple[float, Any]]:
        """Like :meth:`due`, but return ``(delivery_time, item)`` pairs (time in s)."""
        out = []
        with self._lock:
            heap = self._heap
            while heap and heap[0][0] <= now:
                at, _, item = heapq.heappop(heap)
                out.append((at, item))
            self.delivered += len(out)
        return out

    def __repr__(self) -> str:
        return (
            f"Impairment(latency={self.latency!r}, jitter={self.jitter!r}, "
            f"loss_model={self.loss_model!r}, pending={len(self._heap)})"
        )
