"""Record a simulated run to MCAP with the topics, schemas and metadata of a distributed run.

:func:`simulation_sink` opens the file and yields the sink a simulator hands every message a
robot process would publish (``simulate(config, sink=sink)``); they are written with log
time = publish time = the tick's run time (the simulated epoch is the Unix epoch, so a file
starts at t = 0 s), so ``swarm analyze`` reads a simulated and a distributed recording the
same way. The simulator itself is the caller's (``swarm sim --out``): recording needs only
the messages.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import msgspec

from swarm import config as cfg
from swarm.net import keys
from swarm.record import schemas
from swarm.record.foxglove import FoxgloveTap
from swarm.record.writer import RunWriter
from swarm.wire.messages import State, Telemetry

__all__ = ["simulation_sink"]


@contextmanager
def simulation_sink(
    config: cfg.Config, path: Path, config_text: str | None = None,
) -> Iterator[Callable[[State | Telemetry], None]]:
    """Write ``path`` (MCAP) for a simulated run of ``config``; yield the sink for its messages.

    ``config_text`` is the config file's text, kept in the recording's metadata. The file is
    finished (summary, footer) when the block ends, however it ends.
    """
    with RunWriter(path, fsync=False) as writer:
        writer.write_meta(config.name, config_text, 0)
        tap = FoxgloveTap(config, lambda topic, name, obj, ns: writer.write(topic, name, obj,
                                                                            ns, ns))

        def sink(msg: State | Telemetry) -> None:
            ns = round(msg.t * 1e9)
            if isinstance(msg, State):
                writer.write(keys.state_key(msg.formation, msg.robot), schemas.STATE,
                             msgspec.to_builtins(msg), ns, ns)
                tap.on_state(msg.robot, msg.t, msg.x, msg.y, msg.theta, ns)
            else:
                writer.write(keys.telemetry_key(msg.formation, msg.robot), schemas.TELEMETRY,
                             msgspec.to_builtins(msg), ns, ns)

        yield sink
