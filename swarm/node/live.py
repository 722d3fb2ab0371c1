"""A live Foxglove view of a running formation (``swarm launch --foxglove``).

:class:`LiveView` serves the Foxglove WebSocket protocol (through the official
``foxglove-sdk``) from the launcher's process. It subscribes to the formation's states on a
Zenoh session and feeds them to the same :class:`~swarm.record.foxglove.FoxgloveTap` the
recorder uses, so Foxglove's 3D panel shows the robots, their paths and the desired slots
(``/tf``, ``/scene``) while the run goes on; each follower's telemetry is relayed as JSON on
``/telemetry/<robot>`` (at most 10 Hz per follower).

The server and its channels live in their own ``foxglove.Context``, so several views (or a
view and other users of the SDK in the process) never share channels.
"""

from __future__ import annotations

import threading
import time

import foxglove
import msgspec
import zenoh

from swarm import config as cfg
from swarm.net import keys
from swarm.record import schemas
from swarm.record.foxglove import FoxgloveTap
from swarm.wire.messages import WireError, decode_state, decode_telemetry_batch

TELEMETRY_PERIOD = 0.1  # s between relayed telemetry messages of one robot
_JSON = msgspec.json.Encoder()  # what the recorder writes with (the tap's trails are Raw)


class LiveView:
    """A Foxglove WebSocket server showing the formation ``config`` seen on ``session``.

    Parameters
    ----------
    config : Config
        The formation (its name selects the keys; its robots give colours and slots).
    session : zenoh.Session
        An open session that sees the formation's traffic (the launcher's router session).
    host, port : str, int
        Where the WebSocket server listens; port 0 picks a free one (see :attr:`port`).
    """

    def __init__(self, config: cfg.Config, session: zenoh.Session, host: str = "127.0.0.1",
                 port: int = 8765) -> None:
        self.config = config
        self.formation = config.name
        self.host = host
        self._lock = threading.Lock()
        self._closed = False
        self._context = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._next_telemetry: dict[str, float] = {}
        self._ids = {r.id for r in config.robots}  # made-up names get no channel
        self._count: dict[str, int] = {}  # telemetry messages relayed per robot
        self._tap = FoxgloveTap(config, self._write)
        self._server = foxglove.start_server(name=f"swarm {config.name}", host=host, port=port,
                                             context=self._context)
        self.port: int = self._server.port
        self._subs = []
        try:
            self._subs.append(session.declare_subscriber(
                keys.states_glob(self.formation), self._on_state))
            self._subs.append(session.declare_subscriber(
                keys.telemetry_glob(self.formation), self._on_telemetry))
        except BaseException:
            self.close()
            raise

    def _relayed(self, robot: str) -> int:
        """Telemetry messages of ``robot`` relayed so far (for tests and the status line)."""
        with self._lock:
            return self._count.get(robot, 0)

    @property
    def url(self) -> str:
        """``ws://host:port`` of the server."""
        return f"ws://{self.host}:{self.port}"

    # -- Zenoh callbacks (Zenoh's threads): decode, then log under the lock ------------------

    def _on_state(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed[1] not in self._ids:
            return
        try:
            s = decode_state(sample.payload.to_bytes(), self.formation, parsed[1])
        except WireError:
            return
        now = time.time_ns()
        with self._lock:
            if not self._closed:
                self._tap.on_state(s.robot, s.t, s.x, s.y, s.theta, now)

    def _on_telemetry(self, sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is None or parsed[1] not in self._ids:
            return
        try:
            tel = decode_telemetry_batch(sample.payload.to_bytes(), self.formation,
                                         parsed[1])[-1]
        except WireError:
            return
        now = time.time_ns()
        with self._lock:
            # Paced by receive time: a forged far-future stamp must not mute the real ones.
            if self._closed or now < self._next_telemetry.get(tel.robot, -float("inf")):
                return
            self._next_telemetry[tel.robot] = now + TELEMETRY_PERIOD * 1e9
            self._count[tel.robot] = self._count.get(tel.robot, 0) + 1
            self._write(f"/telemetry/{tel.robot}", schemas.TELEMETRY, msgspec.to_builtins(tel),
                        now)

    def _write(self, topic: str, schema_name: str, message: dict, log_ns: int) -> None:
        """Log ``message`` on ``topic`` (called with the lock held)."""
        channel = self._channels.get(topic)
        if channel is None:
            # The recording's own JSON schemas: a live channel reads like a recorded one.
            schema = foxglove.Schema(name=schema_name, encoding="jsonschema",
                                     data=schemas.schema_bytes(schema_name))
            channel = foxglove.Channel(topic, message_encoding="json", schema=schema,
                                       context=self._context)
            self._channels[topic] = channel
        channel.log(_JSON.encode(message), log_time=log_ns)  # as the recording encodes it

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Undeclare the subscribers, close the channels and stop the server (idempotent)."""
        subs, self._subs = self._subs, []
        for s in subs:
            try:
                s.undeclare()
            except Exception:  # noqa: BLE001 - the session may already be closed
                pass
        with self._lock:
            if self._closed:
                return
            self._closed = True
            channels, self._channels = list(self._channels.values()), {}
        for ch in channels:
            ch.close()
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
