"""The recorder's sink: what it admits into a recording, and the writing of it.

:class:`Sink` takes the items of :class:`swarm.record.drain.Inbox` (a data sample or a
liveliness change with its receive time), decodes them with the strict wire decoders, admits
them (:mod:`swarm.record.admission`: the run's epoch, each source's budget, plausibility,
one copy per message, robots of the formation) and writes what passes through
:class:`~swarm.record.writer.RunWriter`, with the Foxglove channels of each state
(:class:`~swarm.record.foxglove.FoxgloveTap`); what does not pass becomes throttled events,
counted in :class:`RecordStats`. It knows nothing of Zenoh or of the process loop of
:func:`swarm.record.recorder.record`: it is fed ``(recv_ns, kind, key, payload)`` items, by that
loop or directly, as the hostile-input tests feed it, and its only clock is their receive
times (made non-decreasing: log times only grow).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

from swarm import config as cfg
from swarm.net import keys
from swarm.record import schemas
from swarm.record.admission import BUDGET, DEFAULT_RATE, PERIOD_NS, Budget, Names, Seen, Throttle
from swarm.record.drain import ALIVE, DATA
from swarm.record.foxglove import FoxgloveTap
from swarm.record.writer import RunWriter
from swarm.wire.bounds import Bounds, epoch_problem
from swarm.wire.messages import (
    WireError,
    decode_start,
    decode_state,
    decode_telemetry_batch,
)

log = logging.getLogger("swarm.record")

DETAIL_MAX = 200
MAX_IGNORED = 100  # distinct ignored keys told apart in RecordStats
LIVELINESS_PER_S = 5  # liveliness events per robot per second; more are counted


# Here, not beside record(): the sink fills most of it, and recorder.py imports this module.
@dataclass
class RecordStats:
    """What :func:`swarm.record.recorder.record` wrote.

    ``counts``: messages written per topic (the events topic included); ``rejected``: payloads
    refused (undecodable, implausible, or for a robot not in the formation; reported as
    throttled ``"rejected"`` events); ``limited``: payloads beyond their source's budget (not
    decoded; throttled ``"limited"`` events); ``duplicates``: copies of a message already
    recorded (not written, no event); ``conflicts``: different messages under a sequence number
    already recorded (written too; throttled ``"conflict"`` events); ``events``: events
    written; ``ignored``: samples on
    formation keys that are neither state nor telemetry (not recorded; at most
    :data:`MAX_IGNORED` keys are told apart); ``overflow``: samples lost because the receive
    queue was full.
    """

    path: str
    counts: dict[str, int] = field(default_factory=dict)
    rejected: int = 0
    limited: int = 0
    duplicates: int = 0
    conflicts: int = 0
    events: int = 0
    ignored: dict[str, int] = field(default_factory=dict)
    overflow: int = 0
    duration: float = 0.0

    @property
    def total(self) -> int:
        """Messages written, all topics."""
        return sum(self.counts.values())

    def ignore(self, key: str) -> None:
        if key not in self.ignored and len(self.ignored) >= MAX_IGNORED:
            key = "(other keys)"
        self.ignored[key] = self.ignored.get(key, 0) + 1


class Sink:
    """Decodes queued samples, admits them (:mod:`swarm.record.admission`) and writes them.

    Admission: robots of the formation only (the config's; without one, names whose data
    passed the rest of these checks: :class:`~swarm.record.admission.Names`), each source
    within its budget (:class:`~swarm.record.admission.Budget`: :data:`BUDGET` times the
    control rate per kind, checked before decoding, so a flood costs little), the run's epoch
    is known (from the start signal or ``epoch_ns``; nothing is recorded before it), the
    payload's form (:mod:`swarm.wire.messages`), its plausibility at its receive time
    (:class:`swarm.wire.bounds.Bounds` of the recorded config, or the default bounds without
    one), one copy per message (a different message under a kept sequence number is a
    conflict: kept too, and reported).
    """

    def __init__(
        self, writer: RunWriter, formation: str, epoch_ns: int, stats: RecordStats,
        config_text: str | None = None,
    ):
        self.writer = writer
        self.config_text = config_text
        config = _config_or_none(config_text)
        self.tap = FoxgloveTap(config,
                               lambda topic, name, obj, ns: writer.write(topic, name, obj, ns, ns))
        self.bounds = Bounds.from_config(config) if config is not None else Bounds()
        self.names = Names({r.id for r in config.robots} if config is not None else None)
        self.budget = Budget(BUDGET * (config.rate if config is not None else DEFAULT_RATE))
        self.throttle = Throttle(lambda ns, robot, detail: self._event(ns, robot, "rejected",
                                                                        detail))
        self.limits = Throttle(lambda ns, robot, detail: self._event(ns, robot, "limited",
                                                                      detail), more="limited")
        self.conflicts = Throttle(lambda ns, robot, detail: self._event(ns, robot, "conflict",
                                                                         detail), more="kept")
        self.lively = Throttle(self._flapping, period_ns=PERIOD_NS // LIVELINESS_PER_S,
                               keep_last=True)
        self.seen: dict[tuple[str, str], Seen] = {}
        self.formation = formation
        self.epoch_ns = int(epoch_ns)
        self.stats = stats
        self.events = keys.events_topic(formation)
        self._last_log = 0
        self._warned = -PERIOD_NS

    def _event(self, log_ns: int, robot: str, event: str, detail: str = "") -> None:
        ev = {
            "t": (log_ns - self.epoch_ns) / 1e9, "robot": robot, "event": event,
            "detail": detail[:DETAIL_MAX],
        }
        self.writer.write(self.events, schemas.EVENT, ev, log_ns, log_ns)
        self.stats.events += 1

    def _flapping(self, log_ns: int, robot: str, detail: str) -> None:
        if detail in ("alive", "gone"):
            self._event(log_ns, robot, detail)
        else:  # the throttle's count of suppressed changes
            self._event(log_ns, robot, "rejected", f"liveliness: {detail}")

    def _refuse(self, log_ns: int, robot: str, key: str, reason: str) -> None:
        self.stats.rejected += 1
        if log_ns - self._warned >= PERIOD_NS:  # the log, like the events, is throttled
            self._warned = log_ns
            log.warning("rejected payload on %s: %s (more in the recording's events)",
                        key[:DETAIL_MAX], reason[:DETAIL_MAX])
        self.throttle.refuse(log_ns, robot, reason)

    def _start(self, log_ns: int, payload: bytes) -> None:
        """The run's start signal: adopt its epoch (the first plausible one) in the metadata."""
        try:
            start = decode_start(payload, self.formation)
        except WireError as exc:
            self._refuse(log_ns, "", "start", f"start: {exc}")
            return
        why = epoch_problem(start.epoch, log_ns / 1e9)
        if why is not None:
            self._refuse(log_ns, "", "start", f"start: {why}")
            return
        if self.epoch_ns:
            return  # robots also keep the first epoch they took; repeats change nothing
        self.epoch_ns = int(round(start.epoch * 1e9))
        self.writer.write_meta(self.formation, self.config_text, self.epoch_ns)

    def _liveliness(self, log_ns: int, kind: int, key: str) -> None:
        if key == keys.recorder_alive_key(self.formation):  # our own token
            return
        parsed = keys.parse(key)
        robot = self.names.token(parsed[1]) if parsed is not None else ""
        if not robot:
            self.stats.ignore(key)
            return
        self.lively.refuse(log_ns, robot, "alive" if kind == ALIVE else "gone")

    def handle(self, recv_ns: int, kind: int, key: str, payload: bytes) -> None:
        log_ns = self._last_log = max(recv_ns, self._last_log)
        if kind != DATA:
            self._liveliness(log_ns, kind, key)
            return
        if key == keys.start_key(self.formation):
            self._start(log_ns, payload)
            return
        parsed = keys.parse(key)
        if parsed is None or parsed[0] != self.formation or parsed[2] not in (
            "state", "telemetry"
        ):
            self.stats.ignore(key)
            return
        _, robot, what = parsed
        if not self.names.may_admit(robot):
            self._refuse(log_ns, "", key, f"{what} of {robot[:DETAIL_MAX]!r}, not a robot of "
                         "the formation")
            return
        # A name not admitted yet (no config) is reported under "" until its data passes,
        # and has no budget of its own until then: made-up names cannot use up the budgets
        # a robot that starts later needs (its first plausible message admits it).
        source = self.names.source(robot)
        if source and not self.budget.take(source, what, log_ns):
            self.stats.limited += 1
            self.limits.refuse(log_ns, source, f"{what}: over its budget of "
                               f"{self.budget.rate:g} a second")
            return
        if not self.epoch_ns:
            # Robots publish only once started: data before the run's epoch is known is not
            # theirs, and its stamps could not be checked against anything.
            self._refuse(log_ns, source, key, f"{what} before the run's start signal (no epoch "
                         "yet; give --epoch-ns if the robots were given --epoch)")
            return
        now = (recv_ns - self.epoch_ns) / 1e9
        try:
            if what == "state":
                msgs: list[Any] = [decode_state(payload, self.formation, robot)]
            else:  # one message, or a batch of them (a robot's telemetry_batch)
                msgs = decode_telemetry_batch(payload, self.formation, robot)
        except WireError as exc:
            self._refuse(log_ns, source, key, f"{what}: {exc}")
            return
        for i, msg in enumerate(msgs):
            # A batch's messages are told apart by their place in it: a replayed batch is a
            # copy, a different one claiming a recorded tick a conflict.
            self._admit(log_ns, now, source, robot, key, what, msg,
                        hash(payload) if len(msgs) == 1 else hash((payload, i)))

    def _admit(self, log_ns: int, now: float, source: str, robot: str, key: str, what: str,
               msg: Any, digest: int) -> None:
        """Check one decoded message's plausibility and novelty, then write it."""
        if what == "state":
            name, why = schemas.STATE, self.bounds.state(msg, now)
        else:
            name, why = schemas.TELEMETRY, self.bounds.telemetry(msg, now)
        if why is not None:
            self._refuse(log_ns, source, key, f"{what}: {why}")
            return
        source = self.names.admit(robot)  # its data passed: a robot of the formation from now
        if not source:
            self._refuse(log_ns, "", key, f"{what} of {robot[:DETAIL_MAX]!r}: no room for "
                         "another robot name")
            return
        verdict = self.seen.setdefault((source, what), Seen()).admit(msg.seq, digest)
        if verdict == Seen.COPY:
            self.stats.duplicates += 1
            return
        if verdict == Seen.CROWDED:
            self._refuse(log_ns, source, key, f"{what}: seq {msg.seq} already has "
                         "the most claims kept")
            return
        if verdict == Seen.CONFLICT:
            # Kept beside the first claim: the analysis judges which is the robot.
            self.stats.conflicts += 1
            self.conflicts.refuse(log_ns, source, f"{what}: seq {msg.seq} claimed by two "
                                  "different messages (two senders under one name?); both kept")
        publish_ns = max(0, self.epoch_ns + round(msg.t * 1e9))
        self.writer.write(key, name, msg, log_ns, publish_ns)  # Structs encode as dicts
        if what == "state":
            self.tap.on_state(robot, msg.t, msg.x, msg.y, msg.theta, log_ns)

    @property
    def last_log(self) -> int:
        """The log time (ns) of the newest message handled."""
        return self._last_log

    def tick(self, now_ns: int | None = None, final: bool = False) -> None:
        """Report the refusals counted since the last event (regularly, and at the end).

        ``now_ns``: the receive clock (ns since the Unix epoch; the wall clock by default).
        """
        now = self._last_log = max(time.time_ns() if now_ns is None else now_ns, self._last_log)
        for throttle in (self.throttle, self.limits, self.conflicts, self.lively):
            throttle.flush(now, final)


def _config_or_none(text: str | None):
    """The formation config for the Foxglove slots, or None if absent or invalid."""
    if not text:
        return None
    try:
        return cfg.parse_config(text, "recorded config")
    except cfg.ConfigError as exc:
        log.warning("config not usable for Foxglove slots: %s", exc)
        return None
