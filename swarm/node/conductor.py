"""The start protocol of a run: wait for every robot's liveliness token, then send the epoch.

``swarm start`` waits until every robot of the formation (and, unless told otherwise, the
recorder) holds its liveliness token, then sends the run's epoch on
``swarm/<formation>/start``, repeating it for a moment so a late subscriber still gets it.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from swarm.net import keys
from swarm.net.stop import StopFlag
from swarm.wire.messages import Start, encode

if TYPE_CHECKING:  # Zenoh loads only when a router or a starter runs, not for `swarm sim`
    import zenoh


def wait_alive(session: zenoh.Session, formation: str, robots: set[str], recorder: bool,
               timeout: float, stop: StopFlag) -> set[str]:
    """Block until ``robots`` (and the recorder) are alive; returns who is still missing."""
    import zenoh

    alive: set[str] = set()
    want = set(robots) | ({".recorder"} if recorder else set())

    def on_alive(sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed[1] in want:  # made-up names are not kept
            (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(parsed[1])

    sub = session.liveliness().declare_subscriber(keys.alive_glob(formation),
                                                  on_alive, history=True)
    t0 = time.monotonic()
    try:
        while not want <= alive and time.monotonic() - t0 < timeout and not stop.is_set():
            time.sleep(0.05)
    finally:
        sub.undeclare()
    return want - alive


def send_start(session: zenoh.Session, formation: str, lead: float = 0.5,
               repeat_for: float = 1.5) -> float:
    """Send the epoch ``now + lead`` (Unix s) on the start key for ``repeat_for`` s; returns it."""
    epoch = time.time() + lead
    payload = encode(Start(formation, epoch))
    while time.time() < epoch + repeat_for - lead:
        session.put(keys.start_key(formation), payload)
        time.sleep(0.1)
    return epoch
