"""The recorder's intake: what reached it over Zenoh, each item with its receive time.

:class:`Inbox` subscribes to a formation's keys and hands the recording thread, at each
:meth:`~Inbox.take`, every sample queued since the last one as ``(recv_ns, kind, key,
payload)``, in receive-time order; ``kind`` is :data:`DATA`, or :data:`ALIVE` / :data:`GONE`
for a liveliness token appearing or vanishing. It is kept apart from the admission and writing
of what it hands out (:mod:`swarm.record.sink`) because it owns the recording's clock: which
stamp a sample's log time starts from (the router's, unless it is not credible), and how much
one drain takes, so that a backlog cannot keep the loop of :func:`swarm.record.recorder.record`
from its writer's flush deadline, and how the intake is shared between the robots.

Fair intake: given the formation's robots (its config), the inbox subscribes to each robot's
state and telemetry key apart, each into its own Zenoh ring buffer, and takes from each at
most its budget (:class:`~swarm.record.admission.Budget`) a drain: a flood on one robot's key
fills that robot's ring (Zenoh drops its oldest samples there, in Rust, without the recorder
spending anything on them) while every other robot's samples wait in their own. Given a way
to open sessions too, each robot's state key and telemetry key come over a session of their
own (up to :data:`SESSIONS_MAX` keys): the router's link to the recorder is per session, and
a flood that fills one key's link leaves the others alone (with one session, the router
dropped other robots' samples on the shared link: 0.2 % of their ticks under a 15 s flood). Without
the robots' names, one queue takes everything, and a flood delays every robot alike.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from swarm.net import keys
from swarm.net.stamps import STAMP_WINDOW_NS, router_ns
from swarm.record.admission import Budget

DRAIN_MAX = 20_000  # samples per drain: the writer's flush deadline is checked between drains
OTHER = 1_000  # ring of the samples on the formation's other keys (start signal, strangers)
DATA, ALIVE, GONE = 0, 1, 2
SESSIONS_MAX = 64  # keys given a session of their own (32 robots); the rest share the recorder's


class Inbox:
    """The hand-off from Zenoh to the recording thread, which sleeps between drains.

    Data samples wait in Zenoh's own queue (a FIFO channel: no Python runs per sample on
    Zenoh's side, and no thread wakes for one; a callback per sample cost the recorder a
    thread switch each, and under load made it slow enough for the router to drop samples
    meant for it). Their receive time is the router's timestamp (the router stamps every
    sample it routes), or the drain's time for a sample without a credible one. Liveliness
    changes are rare and come through a callback that stamps and appends them.
    """

    def __init__(self, session: zenoh.Session, formation: str, capacity: int,
                 robots: list[str] | None = None, budget: Budget | None = None,
                 more: Callable[[], zenoh.Session] | None = None) -> None:
        self.capacity = capacity
        self._items: list[tuple[int, int, str, bytes]] = []
        self._lock = threading.Lock()
        self.overflow = 0
        self.budget = budget
        self._own: dict[str, tuple[str, str]] = {}  # robot key -> (robot, kind)
        # (subscriber, its source): a robot's key, None (everything, or the start signal's
        # ring), or ("", "") for the rest of the formation's keys
        self.routes: list[tuple[Any, tuple[str, str] | None]] = []
        # A robot's ring holds its budget's burst (BURST_S s of it): an honest robot's backlog
        # fits, and what a flood leaves there is taken within that time once it stops.
        ring = max(1, min(capacity, int(budget.capacity))) if budget is not None else capacity
        if robots is None:
            self.data = session.declare_subscriber(keys.formation_glob(formation),
                                                   zenoh.handlers.FifoChannel(capacity))
            self.routes.append((self.data, None))
            return
        opened = 0
        for rid in robots:
            for kind, key in (("state", keys.state_key(formation, rid)),
                              ("telemetry", keys.telemetry_key(formation, rid))):
                own = session
                if more is not None and opened < SESSIONS_MAX:
                    own, opened = more(), opened + 1
                self._own[key] = (rid, kind)
                self.routes.append((own.declare_subscriber(
                    key, zenoh.handlers.RingChannel(ring)), (rid, kind)))
        # The start signal in a ring of its own (a flood elsewhere cannot push it out), and
        # the rest of the formation's keys: what strangers send (the robots' keys and the
        # start's come through their own rings too, and are skipped there).
        start = keys.start_key(formation)
        self.routes.append((session.declare_subscriber(
            start, zenoh.handlers.RingChannel(OTHER)), None))
        self._own[start] = ("", "start")
        self.data = session.declare_subscriber(keys.formation_glob(formation),
                                               zenoh.handlers.RingChannel(OTHER))
        self.routes.append((self.data, ("", "")))

    def take(self) -> list[tuple[int, int, str, bytes]]:
        """What is queued so far, in receive-time order: everything, or with the robots'
        names, at most each robot's budget of its rings."""
        now = time.time_ns()
        items: list[tuple[int, int, str, bytes]] = []
        for sub, source in self.routes:
            now = self._drain(sub, source, now, items)
        with self._lock:
            lively, self._items = self._items, []
        if lively or len(self.routes) > 1:
            # sorted is stable: samples keep their arrival order among equal stamps
            items = sorted(items + lively, key=lambda item: item[0])
        return items

    def _drain(self, sub: Any, source: tuple[str, str] | None, now: int,
               items: list[tuple[int, int, str, bytes]]) -> int:
        """Move ``sub``'s samples into ``items`` (what ``source``'s budget allows)."""
        budget, own = self.budget, self._own
        spent = False
        while not spent and sub is not None and len(items) < DRAIN_MAX:
            sample = sub.try_recv()
            if sample is None:
                break
            # Over its budget, this sample goes on (the sink counts and reports it) and the
            # rest waits in its ring, which drops its oldest when full.
            spent = bool(source and source[0]) and budget is not None and \
                not budget.take(*source, now)
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            key = str(sample.key_expr)
            if source == ("", "") and key in own:
                continue  # its own ring has it
            ns = router_ns(sample)
            if ns is None:
                ns = now
            if ns > now:  # arrived while this drain ran
                now = time.time_ns()
            # A publisher may set its own timestamp: one from the future (log times only grow,
            # so it would drag every later one with it) or from long ago is not believed.
            if not now - STAMP_WINDOW_NS <= ns <= now:
                ns = now
            items.append((ns, DATA, key, sample.payload.to_bytes()))
        return now

    def rest(self) -> list[tuple[int, int, str, bytes]]:
        """Everything still queued, however many drains that takes (the recording's end)."""
        items: list[tuple[int, int, str, bytes]] = []
        while len(batch := self.take()) >= DRAIN_MAX:
            items += batch
        return items + batch

    def undeclare(self) -> None:
        """Undeclare the data subscribers (what they still held is dropped: take it first)."""
        routes, self.routes, self.data = self.routes, [], None
        for sub, _ in routes:
            sub.undeclare()

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        kind = ALIVE if sample.kind == zenoh.SampleKind.PUT else GONE
        with self._lock:
            if len(self._items) >= self.capacity:
                self.overflow += 1
                return
            self._items.append((time.time_ns(), kind, str(sample.key_expr), b""))
