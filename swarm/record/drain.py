"""The recorder's intake: what reached it over Zenoh, each item with its receive time.

:class:`Inbox` subscribes to a formation's keys and hands the recording thread, at each
:meth:`~Inbox.take`, every sample queued since the last one as ``(recv_ns, kind, key,
payload)``, in receive-time order; ``kind`` is :data:`DATA`, or :data:`ALIVE` / :data:`GONE`
for a liveliness token appearing or vanishing. It is kept apart from the admission and writing
of what it hands out (:mod:`swarm.record.sink`) because it owns the recording's clock: which
stamp a sample's log time starts from (the router's, unless it is not credible), and how much
one drain takes, so that a backlog cannot keep the loop of :func:`swarm.record.recorder.record`
from its writer's flush deadline.
"""

from __future__ import annotations

import threading
import time

import zenoh

from swarm.net import keys
from swarm.net.stamps import STAMP_WINDOW_NS, router_ns

DRAIN_MAX = 20_000  # samples per drain: the writer's flush deadline is checked between drains
DATA, ALIVE, GONE = 0, 1, 2


class Inbox:
    """The hand-off from Zenoh to the recording thread, which sleeps between drains.

    Data samples wait in Zenoh's own queue (a FIFO channel: no Python runs per sample on
    Zenoh's side, and no thread wakes for one; a callback per sample cost the recorder a
    thread switch each, and under load made it slow enough for the router to drop samples
    meant for it). Their receive time is the router's timestamp (the router stamps every
    sample it routes), or the drain's time for a sample without a credible one. Liveliness
    changes are rare and come through a callback that stamps and appends them.
    """

    def __init__(self, session: zenoh.Session, formation: str, capacity: int) -> None:
        self.capacity = capacity
        self._items: list[tuple[int, int, str, bytes]] = []
        self._lock = threading.Lock()
        self.overflow = 0
        self.data = session.declare_subscriber(keys.formation_glob(formation),
                                               zenoh.handlers.FifoChannel(capacity))

    def take(self) -> list[tuple[int, int, str, bytes]]:
        """Everything queued so far, in receive-time order (and empty queues)."""
        now, data = time.time_ns(), self.data
        items: list[tuple[int, int, str, bytes]] = []
        while data is not None and len(items) < DRAIN_MAX and \
                (sample := data.try_recv()) is not None:
            if sample.kind != zenoh.SampleKind.PUT:
                continue
            ns = router_ns(sample)
            if ns is None:
                ns = now
            if ns > now:  # arrived while this drain ran
                now = time.time_ns()
            # A publisher may set its own timestamp: one from the future (log times only grow,
            # so it would drag every later one with it) or from long ago is not believed.
            if not now - STAMP_WINDOW_NS <= ns <= now:
                ns = now
            items.append((ns, DATA, str(sample.key_expr), sample.payload.to_bytes()))
        with self._lock:
            lively, self._items = self._items, []
        if lively:  # sorted is stable: samples keep their arrival order among equal stamps
            items = sorted(items + lively, key=lambda item: item[0])
        return items

    def rest(self) -> list[tuple[int, int, str, bytes]]:
        """Everything still queued, however many drains that takes (the recording's end)."""
        items: list[tuple[int, int, str, bytes]] = []
        while len(batch := self.take()) >= DRAIN_MAX:
            items += batch
        return items + batch

    def undeclare(self) -> None:
        """Undeclare the data subscriber (what it still held is dropped: take it first)."""
        if self.data is not None:
            data, self.data = self.data, None
            data.undeclare()

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        kind = ALIVE if sample.kind == zenoh.SampleKind.PUT else GONE
        with self._lock:
            if len(self._items) >= self.capacity:
                self.overflow += 1
                return
            self._items.append((time.time_ns(), kind, str(sample.key_expr), b""))
