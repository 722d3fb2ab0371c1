"""What the recorder lets into a recording, and how it reports what it does not.

A recording must hold each robot's real traffic once, whatever else reaches the router: a
flood of copies, garbage, or messages under made-up robot names. :class:`Seen` keeps one copy
of each ``(robot, kind, seq)``; :class:`Throttle` turns any number of refusals into at most
one event per second per source (the first refusal with its reason, then a count of the
rest), so the event stream is bounded by time, not by what an attacker sends;
:class:`Names` bounds how many distinct robot names the recorder keeps state for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

WINDOW = 4096  # sequence numbers remembered per stream (~40 s at 100 Hz)
PERIOD_NS = 1_000_000_000  # one event per source per second
MAX_NAMES = 256  # robot names kept apart when the config does not say which exist
REASONS = 3  # distinct reasons quoted in a count of refusals
REASON_CHARS = 60


class Seen:
    """One copy of each sequence number per stream, among the last ``capacity`` seen.

    :meth:`admit` tells a new sequence number from an exact copy of a message already kept and
    from a *conflict*: a different message under a sequence number already kept (a second
    sender under one name; the first one kept stays). Only recent sequence numbers are
    remembered, first in first out, so no message, however large its number, can make the
    recorder refuse the real ones that follow.
    """

    NEW, COPY, CONFLICT = "new", "copy", "conflict"

    def __init__(self, capacity: int = WINDOW) -> None:
        self.capacity = capacity
        self._seen: dict[int, int] = {}  # seq -> digest of its payload, oldest first

    def admit(self, seq: int, digest: int = 0) -> str:
        """``"new"`` (keep it), ``"copy"`` or ``"conflict"`` for ``seq`` with ``digest``."""
        known = self._seen.get(seq)
        if known is not None:
            return self.COPY if known == digest else self.CONFLICT
        self._seen[seq] = digest
        if len(self._seen) > self.capacity:
            del self._seen[next(iter(self._seen))]
        return self.NEW


@dataclass
class _Window:
    start_ns: int
    suppressed: int = 0
    last: str = ""
    reasons: list[str] = field(default_factory=list)


@dataclass
class Throttle:
    """At most one event per source per :data:`PERIOD_NS`, the rest counted.

    ``emit(log_ns, source, detail)`` writes an event; :meth:`refuse` calls it for the first
    refusal of a period, and :meth:`flush` reports the count of the others once the period is
    over (call it regularly, and once at the end). With ``keep_last``, the last suppressed
    detail is emitted after the count, so a state that flapped ends on its true value.
    """

    emit: Callable[[int, str, str], None]
    period_ns: int = PERIOD_NS
    keep_last: bool = False
    _windows: dict[str, _Window] = field(default_factory=dict)

    def refuse(self, log_ns: int, source: str, detail: str) -> None:
        w = self._windows.get(source)
        if w is not None and log_ns - w.start_ns < self.period_ns:
            w.suppressed += 1
            w.last = detail
            if len(w.reasons) < REASONS and detail not in w.reasons:
                w.reasons.append(detail)
            return
        if w is not None and w.suppressed:
            self._summary(log_ns, source, w)
        self._windows[source] = _Window(log_ns)
        self.emit(log_ns, source, detail)

    def _summary(self, log_ns: int, source: str, w: _Window) -> None:
        span = (log_ns - w.start_ns) / 1e9
        if self.keep_last:
            self.emit(log_ns, source, f"{w.suppressed} more changes in {span:.1f} s")
            self.emit(log_ns, source, w.last)
            return
        shown = "; ".join(r[:REASON_CHARS] for r in w.reasons)
        self.emit(log_ns, source, f"{w.suppressed} more refused in {span:.1f} s: {shown}")

    def flush(self, log_ns: int, final: bool = False) -> None:
        """Report the periods that are over (all of them if ``final``)."""
        for source, w in list(self._windows.items()):
            if final or log_ns - w.start_ns >= self.period_ns:
                if w.suppressed:
                    self._summary(log_ns, source, w)
                del self._windows[source]


class Names:
    """The robot names the recorder keeps apart: the config's, or the first :data:`MAX_NAMES`.

    Everything else is reported under ``""`` (no robot), so made-up names cannot grow the
    recorder's state or its event stream.
    """

    def __init__(self, known: set[str] | None = None, cap: int = MAX_NAMES) -> None:
        self.known = known
        self.cap = cap
        self._seen: set[str] = set()

    def source(self, robot: str) -> str:
        if self.known is not None:
            return robot if robot in self.known else ""
        if robot in self._seen:
            return robot
        if len(self._seen) < self.cap:
            self._seen.add(robot)
            return robot
        return ""
