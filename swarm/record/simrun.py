"""Record a simulated run to MCAP with the topics, schemas and metadata of a distributed run.

The simulator hands over every message a robot process would publish; they are written with
log time = publish time = the tick's run time (the simulated epoch is the Unix epoch, so a
file starts at t = 0 s), so ``swarm analyze`` reads a simulated and a distributed recording
the same way.
"""

from __future__ import annotations

from pathlib import Path

import msgspec

from swarm import config as cfg
from swarm.net import keys
from swarm.record import schemas
from swarm.record.foxglove import FoxgloveTap
from swarm.record.writer import RunWriter
from swarm.rundata.trace import Trace
from swarm.sim.engine import simulate
from swarm.wire.messages import State, Telemetry


def record_simulation(
    config: cfg.Config, path: Path, config_text: str | None = None, progress=None,
) -> Trace:
    """Simulate ``config`` and write ``path`` (MCAP); returns the trace."""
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

        return simulate(config, progress=progress, sink=sink)
