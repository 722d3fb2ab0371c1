"""A flood on one robot's key at the fastest rate a client can send, beside a live formation
and its recorder: the scenario of ``tests/test_recorder_flood.py`` and ``tools/bench_flood.py``.

A three-robot chain (:data:`TRIO`: r1 -> r2 -> r3, the chain ``tests/test_launch.py``
launches) runs as processes through a router, recorded with its config; a separate flooder
process holds r2's credentials and, from ``start`` s of run time for ``seconds`` s, publishes
copies of r2's newest real state in a tight loop (the fastest a Python client sends; Zenoh
drops what the network cannot take). :func:`shares` says what share of each robot's ticks the
recording holds.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _processes import Procs, wait_alive  # tools/, this module's own directory

from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.wire.messages import Start, encode

# The chain flooded: a config whose ``{duration}`` the run fills in.
TRIO = """
name = "trio"
duration = {duration}
rate = 100.0
d = 0.1
seed = 2

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
omega = "0.15*sin(0.4*t)"

[[robots]]
id = "r2"
pose = [-1.2, -0.3, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 3.0
[robots.link]
stale_after = 0.3

[[robots]]
id = "r3"
pose = [-2.3, -0.5, 0.1]
[robots.follow]
scheme = "l-phi"
leader = "r2"
l = 1.0
phi = 3.0
[robots.link]
stale_after = 0.3
"""

FLOODER = """
import sys, time, zenoh
ep, key, start, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", f'["{ep}"]')
conf.insert_json5("scouting/multicast/enabled", "false")
latest = []
with zenoh.open(conf) as s:
    sub = s.declare_subscriber(key, lambda x: latest.append(x.payload.to_bytes()))
    pub = s.declare_publisher(key)
    while time.time() < start or not latest:
        time.sleep(0.01)
    sub.undeclare()
    payload, n, end = latest[-1], 0, time.time() + seconds
    while time.time() < end:
        for _ in range(1000):
            pub.put(payload)
        n += 1000
    print(n, flush=True)
"""


@dataclass
class Flood:
    """What a flood run gave: the recording, the payloads sent and the exit codes."""

    path: Path
    sent: int
    seconds: float
    codes: dict[str, int]
    logs: dict[str, str]


def router_limits(freq: float) -> dict:
    """A router's Zenoh config (JSON) that lets each client publish at most ``freq`` states and
    ``freq`` telemetry messages a second (Zenoh's ingress downsampling: per connection and
    rule, a message closer than ``1 / freq`` s to the last one let through is dropped)."""
    return {"downsampling": [{
        "id": "per-client", "flows": ["ingress"], "messages": ["put"],
        "rules": [{"key_expr": "swarm/*/*/state", "freq": freq},
                  {"key_expr": "swarm/*/*/telemetry", "freq": freq}]}]}


def run_flood(tmp: Path, seconds: float, start: float = 2.0, tail: float = 2.0,
              limit: float | None = None, flood: bool = True) -> Flood:
    """Run the chain for ``start + seconds + tail`` s with the flood on r2's key, recorded into
    ``tmp / "run.mcap"``; ``limit`` (Hz): the router's per-client limit
    (:func:`router_limits`), none by default; without ``flood``, the same run and flooder
    process sending nothing (the baseline)."""
    duration = start + seconds + tail
    config_file = tmp / "trio.toml"
    config_file.write_text(TRIO.format(duration=duration))
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs(tmp)
    names = ("r1", "r2", "r3")
    try:
        extra = []
        if limit is not None:
            (tmp / "router.json5").write_text(json.dumps(router_limits(limit)))
            extra = ["--zenoh-config", str(tmp / "router.json5")]
        procs.formation(config_file, "trio", names, ep, extra)
        with open_session(zenoh_config("client", connect=[ep])) as s:
            wait_alive(s, [*names, ".recorder"], "trio")
            epoch = time.time() + 0.5
            flooder = subprocess.Popen(
                [sys.executable, "-c", FLOODER, ep, keys.state_key("trio", "r2"),
                 str(epoch + start), str(seconds if flood else 0.0)], stdout=subprocess.PIPE,
                text=True)
            for _ in range(5):
                s.put(keys.start_key("trio"), encode(Start("trio", epoch)))
                time.sleep(0.1)
            out, _ = flooder.communicate(timeout=duration + 60)
        codes = {rid: procs.wait(rid, duration + 60) for rid in names}
        time.sleep(0.5)
        procs.procs["recorder"].terminate()
        codes["recorder"] = procs.wait("recorder", 30)
        codes["flooder"] = flooder.returncode
    finally:
        procs.stop()
    logs = {n: procs.log(n) for n in (*names, "recorder")}
    return Flood(tmp / "run.mcap", int(out.split()[-1]) if out.strip() else 0, seconds, codes,
                 logs)


def shares(run) -> dict[str, dict[str, float]]:
    """Per robot and kind, the share of its ticks (0 to its last ``seq``) the recording holds."""
    out: dict[str, dict[str, float]] = {}
    for kind, table in (("states", run.states), ("telemetry", run.telemetry)):
        for rid, rows in table.items():
            seq = np.unique(rows.seq)
            out.setdefault(rid, {})[kind] = len(seq) / (int(seq[-1]) + 1) if len(seq) else 0.0
    return out
