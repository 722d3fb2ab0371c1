"""A 10 kHz flood of copies and garbage on a leader's key for 20 s, through a live router to
real robot processes and the recorder: the follower keeps its loop and its formation, and the
recording holds every key's real traffic (the flooded one's within its budget) plus a bounded
event stream.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from _processes import Procs, wait_alive
from mcap.reader import make_reader

from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.wire.messages import Start, encode
from tests.test_node_inprocess import PAIR

# Alone on the machine (tools/test runs it after the others): a 10 kHz flood, and a
# follower's loop rate under it.
pytestmark = pytest.mark.serial

FLOOD_S = 20.0
FLOOD_HZ = 10_000
DURATION = FLOOD_S + 6.0


@pytest.mark.slow
def test_a_10_khz_flood_neither_slows_the_follower_nor_fills_the_recording(tmp_path):
    config_file = tmp_path / "pair.toml"
    config_file.write_text(PAIR.format(duration=DURATION))
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs(tmp_path)
    rng = np.random.default_rng(10)
    garbage = [rng.bytes(int(n)) for n in rng.integers(1, 120, 64)]
    latest: list[bytes] = []
    flood = 0
    try:
        procs.formation(config_file, "pair", ["r1", "r2"], ep)
        with open_session(zenoh_config("client", connect=[ep])) as evil:
            wait_alive(evil, ["r1", "r2", ".recorder"])
            sub = evil.declare_subscriber(keys.state_key("pair", "r1"),
                                          lambda s: latest.append(s.payload.to_bytes()))
            epoch = time.time() + 0.5
            for _ in range(10):
                evil.put(keys.start_key("pair"), encode(Start("pair", epoch)))
                time.sleep(0.1)
            pub = evil.declare_publisher(keys.state_key("pair", "r1"))
            t0 = time.monotonic()
            while (elapsed := time.monotonic() - t0) < FLOOD_S:
                # Paced: as many as 10 kHz allows so far, half copies of the leader's newest
                # real state, half garbage.
                due = int(elapsed * FLOOD_HZ) - flood
                for i in range(min(due, 200)):
                    pub.put(latest[-1] if (i % 2 == 0 and latest) else garbage[i % 64])
                    flood += 1
                time.sleep(0.001)
            sub.undeclare()
            pub.undeclare()
        codes = {rid: procs.wait(rid, DURATION + 30) for rid in ("r1", "r2")}
        time.sleep(0.5)
        procs.procs["recorder"].terminate()
        codes["recorder"] = procs.wait("recorder", 15)
    finally:
        procs.stop()
    rate = flood / FLOOD_S
    print(f"flood: {flood} payloads in {FLOOD_S:g} s ({rate:.0f} Hz)")
    assert rate >= 0.95 * FLOOD_HZ
    assert codes == {"r1": 0, "r2": 0, "recorder": 0}, [procs.log(n) for n in codes]
    topics: dict[str, list] = {}
    with open(tmp_path / "run.mcap", "rb") as f:
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
    leader = topics["swarm/pair/r1/state"]
    seqs = [m["seq"] for m in leader]
    # No copy recorded; the flooded key is held to its budget (a few times the control rate),
    # so the leader's states are recorded whole once the flood is over (it ends some 1.5 s
    # into the run, plus the 2 s of budget its queue holds), not during it.
    assert len(set(seqs)) == len(seqs)
    after = [m["seq"] for m in leader if m["t"] > FLOOD_S + 4.0]
    assert len(after) > 100 and sorted(after) == list(range(min(after), max(after) + 1))
    leader_tel = topics["swarm/pair/r1/telemetry"]
    # Every other key is recorded whole: as many as the robot ran ticks, which with the slots
    # it missed (a busy machine's share) make the whole run.
    for topic in ("swarm/pair/r1/telemetry", "swarm/pair/r2/state", "swarm/pair/r2/telemetry"):
        got = sorted(m["seq"] for m in topics[topic])
        assert got == list(range(len(got))), topic
    assert len(leader_tel) + leader_tel[-1]["missed"] >= DURATION * 100 - 1, leader_tel[-1]
    events = topics.get("swarm/pair/events", [])
    refused = [e for e in events if e["event"] == "rejected"]
    limited = [e for e in events if e["event"] == "limited"]
    print(f"recording: {len(leader)} leader states, {len(events)} events "
          f"({len(refused)} of refusals, {len(limited)} of rate limits)")
    assert limited and {e["robot"] for e in limited} == {"r1"}
    # Two sources at most, the first and a count per second, per kind of event.
    assert len(refused) + len(limited) <= 2 * (FLOOD_S + 2) * 2 * 2
    # Not slowed: the flooded follower keeps its slots about as well as the leader beside it,
    # on the same machine at the same time and never flooded, keeps its own (whatever else the
    # machine runs). The flood does cost it CPU (up to 256 payloads decoded and refused a
    # tick), which a busy machine stretches: within 5 % of the slots. A flood that took the
    # loop's thread, as a callback per sample did, costs far more.
    tel = topics["swarm/pair/r2/telemetry"]
    hz, missed = _kept(tel, 1.0, FLOOD_S)
    hz_leader, missed_leader = _kept(leader_tel, 1.0, FLOOD_S)
    print(f"during the flood: follower {hz:.1f} Hz, {missed} missed; leader {hz_leader:.1f} "
          f"Hz, {missed_leader} missed")
    assert missed <= missed_leader + 0.05 * (FLOOD_S - 1.0) * 100
    assert hz >= 0.95 * hz_leader
    tail = [m for m in tel if m["t"] > DURATION - 3 and m["errors"] is not None]
    assert max(abs(e) for m in tail for e in m["errors"]) < 0.02


def _kept(tel: list[dict], t0: float, t1: float) -> tuple[float, int]:
    """A robot's mean tick rate (Hz) over its ticks in ``[t0, t1]`` and the slots it missed
    meanwhile, from its recorded telemetry."""
    during = [m for m in tel if t0 <= m["t"] <= t1]
    span = during[-1]["t"] - during[0]["t"]
    return (len(during) - 1) / span, during[-1]["missed"] - during[0]["missed"]
