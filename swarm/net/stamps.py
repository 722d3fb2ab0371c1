"""Router timestamps: when a Zenoh sample reached the router, and how old such a stamp may be.

A router stamps every sample that comes to it without a timestamp (its hybrid logical clock,
on the wall clock); our publishers never stamp theirs, so on a sample a robot or the recorder
takes in, the stamp says when it reached the router. A publisher may set its own, though, so
every reader also bounds what it believes (:data:`STAMP_WINDOW_NS`, and its own checks).
"""

from __future__ import annotations

import zenoh

# A stamp older than this when it is read is not believed: a process starved of CPU falls
# seconds behind (the recorder of 40 robots with other work on two cores: over 10 s), and its
# samples must still be judged by when they reached the router, not refused as stale.
STAMP_WINDOW_NS = 30_000_000_000


def router_ns(sample: zenoh.Sample) -> int | None:
    """The sample's timestamp in ns since the Unix epoch, or None if it has none."""
    ts = sample.timestamp
    return None if ts is None else ts.get_time_as_ntp64().as_nanos()
