"""What the recorder lets into a recording, and how it reports what it does not.

A recording must hold each robot's real traffic once, whatever else reaches the router: a
flood of copies, garbage, or messages under made-up robot names. :class:`Seen` keeps one copy
of each ``(robot, kind, seq)`` and tells a second, different claim of a sequence number apart
(kept too: which claimer is the robot is for the analysis to judge, not for the race to the
recorder); :class:`Budget` holds each source to its share of the recorder (a few times the
control rate), so that one robot's flood cannot crowd out the others; :class:`Throttle` turns
any number of refusals into at most one event per second per source (the first refusal with
its reason, then a count of the rest), so the event stream is bounded by time, not by what an
attacker sends; :class:`Names` bounds how many distinct robot names the recorder keeps state
for, and admits a name only once it has sent plausible data.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

WINDOW = 4096  # sequence numbers remembered per stream (~40 s at 100 Hz)
PERIOD_NS = 1_000_000_000  # one event per source per second
MAX_NAMES = 256  # robot names kept apart when the config does not say which exist
REASONS = 3  # distinct reasons quoted in a count of refusals
REASON_CHARS = 60
CLAIMS = 4  # distinct messages kept under one sequence number; more are refused
BUDGET = 4.0  # times the control rate a source may send, per kind (room for a rival beside it)
BURST_S = 2.0  # s of budget a source may spend at once (a robot's backlog after a stall)
DEFAULT_RATE = 1000.0  # Hz: the budget's rate when the recorder knows no config


class Seen:
    """One copy of each message per sequence number and stream, among the last ``capacity``.

    :meth:`admit` tells a new sequence number from an exact copy of a message already kept and
    from a *conflict*: a different message under a sequence number already kept (a second
    sender under one name). A conflict is kept beside the first claim, up to :data:`CLAIMS`
    messages per number (more are *crowded*, refused): the first claimer is not the robot
    because it came first. Only recent sequence numbers are remembered, first in first out, so
    no message, however large its number, can make the recorder refuse the real ones that
    follow.
    """

    NEW, COPY, CONFLICT, CROWDED = "new", "copy", "conflict", "crowded"

    def __init__(self, capacity: int = WINDOW, claims: int = CLAIMS) -> None:
        self.capacity = capacity
        self.claims = claims
        self._seen: dict[int, list[int]] = {}  # seq -> digests of its messages, oldest first

    def admit(self, seq: int, digest: int = 0) -> str:
        """``"new"`` or ``"conflict"`` (keep it), ``"copy"`` or ``"crowded"`` (do not) for
        ``seq`` with ``digest``."""
        known = self._seen.get(seq)
        if known is not None:
            if digest in known:
                return self.COPY
            if len(known) >= self.claims:
                return self.CROWDED
            known.append(digest)
            return self.CONFLICT
        self._seen[seq] = [digest]
        if len(self._seen) > self.capacity:
            del self._seen[next(iter(self._seen))]
        return self.NEW


@dataclass
class _Bucket:
    tokens: float
    at_ns: int


class Budget:
    """Each source's share of the recorder: a token bucket per ``(source, kind)``.

    A robot publishes one state and one telemetry message (or batch) per tick, so ``rate``
    (Hz, :data:`BUDGET` times the control rate) leaves it room for jitter, catching up and a
    second sender beside it (whose claims the analysis must see),
    and the bucket holds :data:`BURST_S` s of it for a backlog delivered at once. A source
    beyond its budget (a flood on its key) loses its excess, counted by the caller; the other
    sources keep theirs whatever it sends.
    """

    def __init__(self, rate: float, burst_s: float = BURST_S, cap: int = 4 * MAX_NAMES) -> None:
        if not rate > 0:
            raise ValueError(f"budget rate must be > 0 Hz, got {rate!r}")
        self.rate = float(rate)
        self.capacity = self.rate * burst_s
        self.cap = cap
        self._buckets: dict[tuple[str, str], _Bucket] = {}

    def take(self, source: str, kind: str, now_ns: int) -> bool:
        """Spend one message of ``source``'s ``kind`` budget at ``now_ns``; False if spent.

        Past ``cap`` buckets, new sources share the bucket of ``""`` (made-up names cannot
        grow the recorder's state)."""
        b = self._buckets.get((source, kind))
        if b is None:
            if len(self._buckets) >= self.cap:
                source = ""
            b = self._buckets.setdefault((source, kind), _Bucket(self.capacity, now_ns))
        b.tokens = min(self.capacity, b.tokens + max(0, now_ns - b.at_ns) * 1e-9 * self.rate)
        b.at_ns = max(b.at_ns, now_ns)
        if b.tokens < 1.0:
            return False
        b.tokens -= 1.0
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
    more: str = "refused"  # what the count says of the suppressed ones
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
        self.emit(log_ns, source, f"{w.suppressed} more {self.more} in {span:.1f} s: {shown}")

    def flush(self, log_ns: int, final: bool = False) -> None:
        """Report the periods that are over (all of them if ``final``)."""
        for source, w in list(self._windows.items()):
            if final or log_ns - w.start_ns >= self.period_ns:
                if w.suppressed:
                    self._summary(log_ns, source, w)
                del self._windows[source]


class Names:
    """The robot names the recorder keeps apart: the config's, or the first :data:`MAX_NAMES`
    that sent data passing the bounds.

    :meth:`source` only looks a name up; :meth:`admit` adds one, and the recorder calls it for
    a message it is about to write, never for a liveliness token or a refused payload: made-up
    tokens or garbage under made-up names cannot use up the names before the robots start
    (:meth:`token` keeps the names of tokens apart).
    Everything else is reported under ``""`` (no robot), so made-up names cannot grow the
    recorder's state or its event stream.
    """

    def __init__(self, known: set[str] | None = None, cap: int = MAX_NAMES) -> None:
        self.known = known
        self.cap = cap
        self._seen: set[str] = set()
        self._tokens: set[str] = set()

    def source(self, robot: str) -> str:
        """``robot`` if it is a robot of the formation (known so far), else ``""``."""
        if self.known is not None:
            return robot if robot in self.known else ""
        return robot if robot in self._seen else ""

    def may_admit(self, robot: str) -> bool:
        """Whether data of ``robot`` may be checked for admission (a name not known yet)."""
        if self.known is not None:
            return robot in self.known
        return robot in self._seen or len(self._seen) < self.cap

    def token(self, robot: str) -> str:
        """``robot`` as the source of a liveliness change (``""``: none). Names seen only in
        tokens are kept apart from the robots' (at most ``cap`` of them): their changes are
        recorded, but they make no robot, and cannot use up the names data needs."""
        if self.known is not None or robot in self._seen:
            return self.source(robot)
        if robot in self._tokens or len(self._tokens) < self.cap:
            self._tokens.add(robot)
            return robot
        return ""

    def admit(self, robot: str) -> str:
        """``robot`` as a source from now on, once its data passed (``""`` if no room)."""
        if self.known is None and robot not in self._seen and len(self._seen) < self.cap:
            self._seen.add(robot)
        return self.source(robot)
