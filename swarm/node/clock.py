"""A robot's clock: seconds since the run's shared epoch, on the monotonic clock.

The epoch is a wall-clock instant (Unix time, s) that every process of a run agrees on; each
process maps it once onto its own monotonic clock, so its loop is immune to wall-clock steps
while its stamps stay comparable with the other processes' (to within their clocks' offset,
zero on one machine).
"""

from __future__ import annotations

import math
import time


class RunClock:
    """Time since ``epoch`` (Unix s), read from ``time.monotonic``.

    The epoch may be set later with :meth:`start` (a robot waiting for the run's start
    signal); until then :meth:`now` is ``-inf`` and :attr:`started` is False.
    """

    def __init__(self, epoch: float | None = None) -> None:
        self.epoch: float | None = None
        self._mono0 = math.inf
        if epoch is not None:
            self.start(epoch)

    @property
    def started(self) -> bool:
        return self.epoch is not None

    def start(self, epoch: float) -> None:
        """Fix the epoch (Unix s); later calls are ignored (the start signal is repeated)."""
        if self.epoch is None:
            self._mono0 = time.monotonic() + (epoch - time.time())
            self.epoch = epoch

    def now(self) -> float:
        """Seconds since the epoch (negative before it, ``-inf`` before :meth:`start`)."""
        return time.monotonic() - self._mono0

    def sleep_until(self, t: float, stop=None) -> None:
        """Sleep until run time ``t`` s, returning early when ``stop`` (a StopFlag) is set."""
        # Waits in slices of at most a second: the wait returns on time even for an absurd
        # target (threading.Event.wait overflows on huge timeouts) and stays interruptible.
        while True:
            delay = t - self.now()
            if not delay > 0:
                return
            if stop is not None:
                if stop.wait(min(delay, 1.0)):
                    return
            else:
                time.sleep(min(delay, 1.0))

    def to_unix_ns(self, t: float) -> int:
        """Run time ``t`` as Unix nanoseconds (for MCAP publish times)."""
        return int(round(((self.epoch or 0.0) + t) * 1e9))
