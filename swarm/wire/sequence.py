"""Sequence guard of one sender's stream: newest first, and never locked out by a forger.

A receiver keeps only samples that advance the sender's sequence number (replays and reordered
samples are refused). That rule alone lets one forged sample with a huge sequence number lock
the real sender out for the rest of the run, so admission is also bounded by time: a robot's
sequence number counts its ticks, and its ticks are at least one control period ``dt`` apart
in run time, so between two of its samples

    seq_b - seq_a <= (t_b - t_a) / dt + SLACK.

A sample that breaks this is refused however new it claims to be. An exact copy of a sample
already taken (same sequence number, stamp and content) is a replay and is simply refused.
A stream that the guard keeps refusing but which is consistent in itself (:data:`RESYNC`
samples in a row, each one sequence number and at least one period after the last) is a
sender that restarted or was locked out by someone else's sample: the guard resynchronises
on it and bumps :attr:`SequenceGuard.generation`, so consumers drop what they kept of the
old stream.

A resync means two streams claimed one name (a forger that outran the real robot, or the
real robot against a forger's stream): either way the name's data cannot be trusted for a
while, so a resync marks the stream *contested* until :data:`CONTEST_HOLD` after it, and the
follower brakes rather than follow either (a forger that keeps outrunning the real robot
keeps it contested). Without authentication that is the best a receiver can do; with it, a
second sender cannot exist (docs/security.md).

A follower's inbox judges network data by :class:`swarm.wire.stream.LeaderStream` (the same
sequence rule, :func:`follows`, with the motion and probation); this guard keeps the streams
checked by sequence alone (an inbox without bounds, the simulator's trusted path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SLACK = 2  # sequence numbers: rounding of tick times to slots, a tick exactly on a boundary
RESYNC = 3  # consistent refused samples in a row that replace the stream being followed
CONTEST_HOLD = 1.0  # s after the last resync of a contest during which the stream is distrusted
ACCEPTED = 64  # accepted samples remembered, so that their copies are known as copies


def follows(a_seq: int, a_t: float, seq: int, t: float, dt: float | None) -> bool:
    """Whether the sample ``(seq, t)`` can come after ``(a_seq, a_t)`` from one sender whose
    ticks are at least ``dt`` s apart (None: only "newer" is checked)."""
    if seq <= a_seq:
        return False
    if dt is None:
        return True
    return t > a_t and seq - a_seq <= (t - a_t) / dt + SLACK


@dataclass
class _Mark:
    seq: int
    t: float


class SequenceGuard:
    """Admits samples ``(seq, t)`` of one sender that are newer and plausible.

    Parameters
    ----------
    dt : float, optional
        The sender's control period (s). Without it, sequence jumps are not bounded by time
        (the simulator's trusted path) and only "newer than the last" is checked.
    """

    def __init__(self, dt: float | None = None) -> None:
        self.dt = dt
        self.last: _Mark | None = None
        self.generation = 0
        self.resyncs = 0
        self.contested_until = -math.inf  # sender time (s)
        self._last_resync = -math.inf
        self._run: list[_Mark] = []
        self._accepted: dict[int, tuple] = {}  # the last ACCEPTED samples: seq -> (t, digest)

    def _follows(self, a: _Mark, seq: int, t: float) -> bool:
        """Whether ``(seq, t)`` can come after ``a`` from the same sender."""
        return follows(a.seq, a.t, seq, t, self.dt)

    def admit(self, seq: int, t: float = 0.0, digest: object = None,
              continues: bool = True) -> bool:
        """True if the sample ``(seq, t)`` (t in s) is accepted as the sender's newest.

        ``digest`` identifies the sample's content (e.g. its hash), so that an exact copy of
        a sample already taken is told from a different sample under the same number;
        ``continues`` is False when the caller found the sample's content inconsistent with
        the last accepted one (it is then refused, but may still belong to a rival stream).
        """
        if self.last is None or (continues and self._follows(self.last, seq, t)):
            self.last = _Mark(seq, t)
            self._accepted[seq] = (t, digest)
            if len(self._accepted) > ACCEPTED:
                del self._accepted[next(iter(self._accepted))]
            return True
        if self._accepted.get(seq) == (t, digest):
            return False  # a copy of a sample already taken: a replay, not a rival stream
        # Refused: does it continue the refused stream (kept across admissions, so a forger
        # that interleaves with the real sender cannot keep it from ever completing)?
        if self._run and not (seq == self._run[-1].seq + 1 and self._follows(self._run[-1],
                                                                            seq, t)):
            self._run.clear()
        self._run.append(_Mark(seq, t))
        if len(self._run) < RESYNC:
            return False
        self.last = self._run[-1]
        self._run.clear()
        self.generation += 1
        self.resyncs += 1
        # Whichever stream won, the name had two: trust neither for a while.
        self.contested_until = t + CONTEST_HOLD
        self._last_resync = t
        return True

    def contested(self, now: float) -> bool:
        """Whether two streams under this sender's name fought within the last
        :data:`CONTEST_HOLD` s (``now`` in the sender's run time, s)."""
        return now < self.contested_until
