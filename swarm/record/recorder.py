"""The recorder: everything a formation publishes over Zenoh, into one MCAP file.

Data samples wait in Zenoh's own queues (one per robot and kind when the config names the
robots, so that a flood on one robot's key cannot crowd out the others) and liveliness
changes are stamped by a callback (:mod:`swarm.record.drain`); the calling thread drains them every
``min(0.05, flush_every / 10)`` s (and before each :data:`SLICE` items while it is behind) and
hands them to :class:`~swarm.record.sink.Sink`, which
decodes them with the strict wire decoders, admits them and writes JSON messages through
:class:`~swarm.record.writer.RunWriter`:

- ``swarm/<f>/<robot>/state`` -> channel of the same topic, schema ``swarm.State``;
- ``swarm/<f>/<robot>/telemetry`` -> schema ``swarm.Telemetry``, one MCAP message per tick
  also when the robot sends its telemetry in batches (``telemetry_batch``);
- liveliness tokens ``swarm/<f>/<robot>/alive`` appearing / vanishing, and payloads refused
  (throttled: :mod:`swarm.record.admission`) -> ``swarm.Event`` on ``swarm/<f>/events``.

Log time is the receive time (ns since the Unix epoch, made non-decreasing in file order): the
router's Zenoh timestamp of the sample (when it received it), else the recorder's;
publish time is ``epoch_ns + t * 1e9`` from the sender's stamp ``t`` (events: receive time).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from swarm.net import keys, teardown
from swarm.net.stop import StopFlag
from swarm.record.admission import Budget
from swarm.record.drain import Inbox
from swarm.record.sink import RecordStats
from swarm.record.sink import Sink as _Sink  # the name tests import from here
from swarm.record.writer import RunWriter

SLICE = 1_000  # items handled between two drains of Zenoh's queue (some 30 ms of work here)


def record(
    session: zenoh.Session, formation: str, path: str | Path, stop: StopFlag,
    config_text: str | None = None, flush_every: float = 0.5, epoch_ns: int = 0,
    *, until: float | None = None, capacity: int = 100_000,
    more: Callable[[], zenoh.Session] | None = None,
) -> RecordStats:
    """Record ``swarm/<formation>/**`` and its liveliness tokens into the MCAP file ``path``.

    Runs until ``stop`` is set, then writes what was still queued, closes the file (summary
    and footer) and only then undeclares its subscribers and token (each within
    :data:`swarm.net.teardown.TEARDOWN_S`). Refused payloads are counted and reported as
    throttled events, never raised; copies of a message already recorded are dropped. At most
    ``flush_every`` s of data is lost if the process is killed.

    Parameters
    ----------
    session : zenoh.Session
        An open session (the caller closes it).
    formation : str
        Formation name (the second chunk of every key).
    path : str or Path
        Output MCAP file.
    stop : StopFlag
        Ends the recording when set.
    config_text : str, optional
        The run's config, stored in the ``swarm/<formation>/meta`` metadata record.
    flush_every : float
        Durability bound, s.
    epoch_ns : int
        The run epoch (ns since the Unix epoch) that message stamps ``t`` count from.
    until : float, optional
        End once the run is this many seconds past its epoch (wall clock), however late the
        start came: a run's duration plus a margin for the last messages in flight.
    more : callable, optional
        Opens another session like ``session`` (the caller closes them all, after this
        returns): with the config's robots, each robot's state and telemetry keys come over a
        session of their own (:mod:`swarm.record.drain`), so that a flood on one key's link
        costs the others nothing.
    capacity : int
        Receive queue size (samples, and liveliness changes apart); liveliness changes
        beyond it are counted in ``overflow`` and dropped, samples beyond it wait in Zenoh
        (with the config's robots, per robot and kind, beyond which its oldest are dropped:
        an honest robot sends far less than its budget, which is taken from its queue at
        each drain).
        A recorder behind its input keeps up to this many drained items (their payloads
        copied out of Zenoh), and one drain more, waiting for the sink.
    """
    t0 = time.monotonic()
    stats = RecordStats(path=str(path))
    tick = min(0.05, flush_every / 10)
    declared: list[tuple[str, Any]] = []  # undeclared once the file is finished
    try:
        with RunWriter(path, flush_every=flush_every) as writer:
            writer.write_meta(formation, config_text, epoch_ns)
            sink = _Sink(writer, formation, epoch_ns, stats, config_text)
            known = sink.names.known  # the config's robots: each gets its own intake
            inbox = Inbox(session, formation, capacity,
                          sorted(known) if known is not None else None, Budget(sink.budget.rate),
                          more)
            declared.append(("data subscriber", inbox))
            declared.append(("liveliness subscriber", session.liveliness().declare_subscriber(
                keys.alive_glob(formation), inbox.on_liveliness, history=True,
            )))
            # Declared once subscribed: whoever waits for the recorder may start the run.
            declared.append(("liveliness token", session.liveliness().declare_token(
                keys.recorder_alive_key(formation))))
            pending: deque[tuple[int, int, str, bytes]] = deque()
            while not stop.wait(0.0 if pending else tick):
                # Zenoh's queue is emptied before each slice of work, not once per drain: a
                # sample waiting there holds Zenoh's receive buffer (a recorder seconds behind
                # 40 robots grew to 600-700 MiB), a copied payload here a few hundred bytes.
                if len(pending) < capacity:
                    pending.extend(inbox.take())
                for _ in range(min(SLICE, len(pending))):
                    sink.handle(*pending.popleft())
                # On the samples' own clock: the wall clock runs ahead of a backlog (a
                # recorder starved of CPU), and log times only grow, so it would drag
                # every later one to it. Refused samples move that clock too.
                sink.tick(sink.last_log)
                writer.poll()
                if until is not None and sink.epoch_ns and \
                        time.time_ns() >= sink.epoch_ns + until * 1e9:
                    break
            # What was queued when the recording ended goes in, and the file is finished
            # (summary, footer) before anything is undeclared: an undeclare can wedge in
            # Zenoh (swarm.net.teardown), and the file must not wait on it.
            pending.extend(inbox.rest())
            for item in pending:
                sink.handle(*item)
            sink.tick(final=True)
            stats.counts = dict(writer.counts)
    finally:
        teardown.undeclare(declared, "the recorder")
    stats.overflow = inbox.overflow
    stats.duration = time.monotonic() - t0
    return stats
