"""10,000 hostile payloads through a live router to real processes: robots waiting for the
start, a leader and its follower while they run, and the recorder; then ``swarm analyze`` of
what was recorded. Nothing may die, print a traceback, freeze the run or lose the formation.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from _processes import Procs, wait_alive

from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.wire.messages import Start, State, encode
from tests.conftest import run_swarm
from tests.hostile import start_payloads, state_payloads, telemetry_payloads
from tests.test_hostile import _pair, role_pose
from tests.test_node_inprocess import PAIR

# Alone on the machine (tools/test runs it after the others): 10,000 hostile payloads
# through a live router, and the formation's own loop rate and errors under them.
pytestmark = pytest.mark.serial

DURATION = 14.0


@pytest.mark.slow
def test_10000_hostile_payloads_kill_nothing_and_the_formation_holds(tmp_path):
    config_file = tmp_path / "pair.toml"
    config_file.write_text(PAIR.format(duration=DURATION))
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs(tmp_path)
    rng = np.random.default_rng(2026)
    sent = {"start": 0, "state": 0, "telemetry": 0}
    try:
        procs.formation(config_file, "pair", ["r1", "r2"], ep)
        with open_session(zenoh_config("client", connect=[ep])) as evil:
            wait_alive(evil, ["r1", "r2", ".recorder"])
            # -- while everyone waits for the start: 2,500 forged start signals --------------
            for p in start_payloads(rng, "pair", time.time(), 2500):
                evil.put(keys.start_key("pair"), p)
                sent["start"] += 1
            time.sleep(1.0)
            assert all(p.poll() is None for p in procs.procs.values()), "a process died"
            assert not (tmp_path / "r1.log").read_text().count("ticks")  # still waiting
            # -- the real start -----------------------------------------------------------
            epoch = time.time() + 0.5
            for _ in range(10):
                evil.put(keys.start_key("pair"), encode(Start("pair", epoch)))
                time.sleep(0.1)
            # -- while they run: 3,750 on the leader's state key, 3,750 on the follower's
            # telemetry key, in bursts over the first 6 s ------------------------------------
            config = _pair()
            from swarm.agent.role import FollowerRole, telemetry

            role = FollowerRole(config, config.robot("r2"), None)
            tel = telemetry("pair", "r2", 0, 0.0, role.tick(0.0, role_pose(0)), role.inboxes,
                            100.0, 0)
            import msgspec

            for _burst in range(25):
                t = time.time() - epoch
                k = max(0, int(t * 100))
                old = State("pair", "r1", k, t - 30.0, 0.6 * t, 0.0, 0.0, 0.6, 0.0)
                for p in state_payloads(rng, old, 148):
                    evil.put(keys.state_key("pair", "r1"), p)
                # Two plausible forgeries per burst that try to lock the leader out.
                for seq in (k + 40, k + 45):
                    evil.put(keys.state_key("pair", "r1"),
                             encode(State("pair", "r1", seq, t + 0.4, 5.0, 5.0, 0.0, 0.6, 0.0)))
                sent["state"] += 150
                for p in telemetry_payloads(rng, msgspec.structs.replace(tel, seq=k, t=t - 30),
                                            150):
                    evil.put(keys.telemetry_key("pair", "r2"), p)
                sent["telemetry"] += 150
                time.sleep(0.25)
        codes = {}
        for rid in ("r1", "r2"):
            codes[rid] = procs.wait(rid, DURATION + 30)
        time.sleep(0.5)
        procs.procs["recorder"].terminate()
        codes["recorder"] = procs.wait("recorder", 15)
    finally:
        procs.stop()
    assert sum(sent.values()) == 10_000
    for name in ("r1", "r2", "recorder"):
        assert codes[name] == 0, procs.log(name)
        assert "Traceback" not in procs.log(name), procs.log(name)
    assert "start signal refused" in procs.log("r1")
    # -- what was recorded: each real state once, no forgery, the formation kept --------------
    from mcap.reader import make_reader

    states: dict[str, list] = {}
    tel: list[dict] = []
    leader_tel: list[dict] = []
    with open(tmp_path / "run.mcap", "rb") as f:
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            obj = json.loads(message.data)
            if channel.topic.endswith("/state"):
                states.setdefault(channel.topic, []).append(obj)
            elif channel.topic == "swarm/pair/r2/telemetry":
                tel.append(obj)
            elif channel.topic == "swarm/pair/r1/telemetry":
                leader_tel.append(obj)
    leader = states["swarm/pair/r1/state"]
    seqs = [m["seq"] for m in leader]
    # Every state the leader published, once (but what its key's budget left out while the
    # bursts ran), and beside it the plausible forgeries that claimed one of its numbers: the
    # recording keeps both claims, for the analysis to judge. The leader ran its ticks, which
    # with the slots it missed on a busy machine make the whole run.
    ran = leader_tel[-1]["seq"] + 1
    assert len(seqs) - len(set(seqs)) <= 2 * 25 and max(seqs) < ran
    assert len(set(seqs)) >= ran - 6 * 25, (len(set(seqs)), ran)
    assert ran + leader_tel[-1]["missed"] >= DURATION * 100 - 1, leader_tel[-1]
    # The forgeries (at 5 m, 5 m) that passed the bounds: at most one per burst
    forged = [m for m in leader if m["x"] == 5.0 and m["y"] == 5.0]
    assert len(forged) <= 25
    tail = [m for m in tel if m["t"] > DURATION - 3 and m["errors"] is not None]
    assert tail and all(m["status"] == "ok" for m in tail)
    assert max(abs(e) for m in tail for e in m["errors"]) < 0.05
    # Of the 3,750 hostile states, those that reached the follower (a busy router drops some)
    # were refused; what it took in is the leader's real states and at most the forgeries.
    r1 = tel[-1]["links"]["r1"]
    assert r1["rejected"] > 0.5 * 3750, r1
    assert r1["received"] - r1["rejected"] <= len(seqs) + 2 * 25, (r1, len(seqs))
    # -- and the analysis of that recording ------------------------------------------------
    res = run_swarm("analyze", str(tmp_path / "run.mcap"), "--json")
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    doc = json.loads(res.stdout)
    assert doc["diverged"] is False and all(math.isfinite(x) for x in doc["links"][0]["final"])
