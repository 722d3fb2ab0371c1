"""The live Foxglove view on real in-process Zenoh sessions, read by a WebSocket client."""

from __future__ import annotations

import json
import math
import struct
import threading
import time

import pytest

from swarm import config as cfg
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.wire.messages import LinkStats, State, Telemetry, encode
from tests.conftest import ROOT

websockets_client = pytest.importorskip("websockets.sync.client")
pytest.importorskip("foxglove")

from swarm.node.live import LiveView  # noqa: E402 - after the skip checks

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk 0.30 accepts (not foxglove.websocket.v1)


def _publish(session, config: cfg.Config, stop: threading.Event) -> None:
    """States of every robot on a circle, 0.05 s of run time per round, until ``stop``."""
    pubs = {r.id: session.declare_publisher(f"swarm/{config.name}/{r.id}/state")
            for r in config.robots}
    pubs["tel"] = session.declare_publisher(f"swarm/{config.name}/r2/telemetry")
    try:
        for seq in range(3000):
            if stop.is_set():
                return
            t = 0.05 * seq
            for i, r in enumerate(config.robots):
                a = 0.2 * t - 0.5 * i
                pubs[r.id].put(encode(State(config.name, r.id, seq, t, 3 * math.cos(a),
                                            3 * math.sin(a), a + math.pi / 2, 0.6, 0.2)))
            pubs["tel"].put(encode(Telemetry(
                config.name, "r2", seq, t, "ok", (0.01, 0.02), None, (0.6, 0.2), (0.6, 0.2),
                False, {"r1": LinkStats(received=seq)}, 100.0, 0)))
            # Refused payloads are dropped by the view, not fatal to it.
            pubs[config.robots[0].id].put(b"\x00not msgpack")
            time.sleep(0.005)
    finally:
        for p in pubs.values():
            p.undeclare()


def test_live_view_serves_robots_to_a_foxglove_client():
    config = cfg.load_config(ROOT / "configs" / "chain5.toml")
    ids = {r.id for r in config.robots}
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    stop = threading.Event()
    with open_session(zenoh_config("router", listen=[endpoint])) as router, \
            open_session(zenoh_config("client", connect=[endpoint])) as client, \
            LiveView(config, router, port=free_port()) as view:
        assert view.url == f"ws://127.0.0.1:{view.port}"
        pub = threading.Thread(target=_publish, args=(client, config, stop), daemon=True)
        pub.start()
        try:
            deadline = time.monotonic() + 10.0

            def recv(ws):
                left = deadline - time.monotonic()
                assert left > 0, "timed out waiting for the server"
                return ws.recv(timeout=left)

            with websockets_client.connect(view.url, subprotocols=[SUBPROTOCOL],
                                           open_timeout=5, close_timeout=2) as ws:
                assert ws.subprotocol == SUBPROTOCOL
                first = json.loads(recv(ws))
                assert first["op"] == "serverInfo"
                channels: dict[str, dict] = {}
                while not {"/tf", "/scene", "/telemetry/r2"} <= channels.keys():
                    msg = recv(ws)
                    assert isinstance(msg, str)
                    doc = json.loads(msg)
                    if doc["op"] == "advertise":
                        channels.update({c["topic"]: c for c in doc["channels"]})
                assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
                assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
                assert channels["/telemetry/r2"]["schemaName"] == "swarm.Telemetry"
                for topic in ("/tf", "/scene"):
                    assert channels[topic]["encoding"] == "json"
                    assert channels[topic]["schemaEncoding"] == "jsonschema"
                    assert json.loads(channels[topic]["schema"])["title"] == \
                        channels[topic]["schemaName"]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 7, "channelId": channels["/scene"]["id"]}]}))
                seen: set[str] = set()
                frames = 0
                while seen != ids:
                    msg = recv(ws)
                    if isinstance(msg, str):  # more advertisements, status: not data
                        continue
                    opcode, sub_id, stamp = struct.unpack_from("<BIQ", msg)
                    assert (opcode, sub_id) == (0x01, 7)
                    assert stamp > 1_000_000_000 * 1_000_000_000  # Unix ns, after 2001
                    scene = json.loads(msg[13:])
                    frames += 1
                    seen |= {e["id"].removeprefix("robot/") for e in scene["entities"]
                             if e["id"].startswith("robot/")}
                    assert any(e["id"].startswith("path/") for e in scene["entities"])
                    slots = [e for e in scene["entities"] if e["id"].startswith("slot/")]
                    assert all(e["spheres"] for e in slots)
                assert frames >= 1
        finally:
            stop.set()
            pub.join(5)
    assert not pub.is_alive()
    view.close()  # idempotent


def test_made_up_robots_and_far_future_stamps_do_not_reach_or_mute_the_view():
    config = cfg.load_config(ROOT / "configs" / "chain5.toml")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open_session(zenoh_config("router", listen=[endpoint])) as router, \
            open_session(zenoh_config("client", connect=[endpoint])) as client, \
            LiveView(config, router, port=free_port()) as view:
        def tel(robot: str, seq: int, t: float) -> bytes:
            return encode(Telemetry(config.name, robot, seq, t, "ok", None, None, (0.0, 0.0),
                                    (0.0, 0.0), False, {}, 100.0, 0))

        for i in range(50):  # made-up names: no channel each
            client.put(f"swarm/{config.name}/x{i}/telemetry", tel(f"x{i}", 0, 0.0))
            client.put(f"swarm/{config.name}/x{i}/state",
                       encode(State(config.name, f"x{i}", 0, 0.0, 0, 0, 0, 0, 0)))
        client.put(f"swarm/{config.name}/r2/telemetry", tel("r2", 1, 1e8))  # far future
        time.sleep(0.3)
        client.put(f"swarm/{config.name}/r2/telemetry", tel("r2", 2, 0.5))
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and view._relayed("r2") < 2:
            time.sleep(0.05)
        assert view._relayed("r2") == 2  # the real one after the forged one still shows
        assert not any("/x" in topic for topic in view._channels)
