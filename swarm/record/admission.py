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

WINDOW = 4096  # sequence numbers behind the newest that are still told apart (~40 s at 100 Hz)
PERIOD_NS = 1_000_000_000  # one event per source per second
MAX_NAMES = 256  # robot names kept apart when the config does not say which exist
REASONS = 3  # distinct reasons quoted in a count of refusals
REASON_CHARS = 60


class Seen:
    """One copy of each sequence number per stream; anything older than the window is refused."""

    def __init__(self, window: int = WINDOW) -> None:
        self.window = window
        self.newest: int | None = None
        self._seqs: set[int] = set()

    def admit(self, seq: int) -> bool:
        """True the first time ``seq`` is seen (and it is within the window of the newest)."""
        if self.newest is not None and (seq <= self.newest - self.window or seq in self._seqs):
            return False
        self._seqs.add(seq)
        if self.newest is None or seq > self.newest:
            self.newest = seq
        if len(self._seqs) > 2 * self.window:
            floor = self.newest - self.window
            self._seqs = {s for s in self._seqs if s > floor}
        return True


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
