"""Which names a recorder records as robots, through real Zenoh sessions into a real MCAP
file: without ``--config``, only names whose data passed the bounds (made-up liveliness tokens
and garbage under made-up names, sent before the robots start, take no slot and leave every
real message recorded); with it, only the config's robots."""

from __future__ import annotations

import math
import threading
import time

import pytest
import zenoh

from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.record.admission import MAX_NAMES
from swarm.record.reader import read_run
from swarm.record.recorder import record
from swarm.wire.messages import encode
from tests.test_node_inprocess import PAIR
from tests.test_record import _state, _telemetry, _wait

N = 30  # states and telemetry per real robot
FAKES = MAX_NAMES + 44  # more made-up names than the recorder keeps apart


@pytest.mark.parametrize("with_config", [False, True])
def test_made_up_names_before_the_robots_start_cannot_crowd_out_the_real_ones(
        tmp_path, with_config):
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "run.mcap"
    epoch = time.time_ns()
    # With a config: the formation "rec" of robots A and B; the made-up names' data then
    # passes every bound but the name.
    config = PAIR.format(duration=30.0).replace('"pair"', '"rec"').replace(
        '"r1"', '"A"').replace('"r2"', '"B"') if with_config else None
    block = zenoh.CongestionControl.BLOCK
    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as evil, \
            open_session(zenoh_config("client", connect=[ep])) as robots, \
            open_session(zenoh_config("client", connect=[ep])) as rec_session:
        # Before the recorder and the robots: tokens under made-up names (their history
        # reaches the recorder at once), kept declared throughout.
        tokens = [evil.liveliness().declare_token(keys.alive_key("rec", f"fake{i}"))
                  for i in range(FAKES)]
        stop = StopFlag(install=False)
        result: dict = {}
        th = threading.Thread(target=lambda: result.update(stats=record(
            rec_session, "rec", out, stop, config_text=config, epoch_ns=epoch)), daemon=True)
        th.start()
        try:
            _wait(lambda: any(r.ok for r in evil.liveliness().get(
                keys.recorder_alive_key("rec"), timeout=1.0)), 10, "the recorder")
            t = (time.time_ns() - epoch) / 1e9
            # Made-up names' data: implausible (no name from it) or, with a config, plausible.
            for i in range(FAKES):
                bad = {} if with_config else {"x": math.nan}
                evil.put(keys.state_key("rec", f"fake{i}"),
                         encode(_state(f"fake{i}", 1, t, **bad)), congestion_control=block)
            pubs = {(r, k): robots.declare_publisher(
                keys.state_key("rec", r) if k == "state" else keys.telemetry_key("rec", r),
                congestion_control=block) for r in ("A", "B") for k in ("state", "telemetry")}
            _wait(lambda: all(p.matching_status.matching for p in pubs.values()), 10,
                  "the recorder's subscribers")
            for seq in range(N):
                for r in ("A", "B"):
                    t = (time.time_ns() - epoch) / 1e9
                    pubs[(r, "state")].put(encode(_state(r, seq, t, x=0.001 * seq,
                                                         y=0.0, v=0.1, omega=0.0)))
                    pubs[(r, "telemetry")].put(encode(_telemetry(r, seq, t)))
                time.sleep(0.01)
            _wait(lambda: all(len(read_run(out).states.get(r, [])) == N for r in "AB"), 15,
                  "every real state")
        finally:
            stop.set()
            th.join(timeout=15)
            for tok in tokens:
                tok.undeclare()
    assert "stats" in result
    run = read_run(out)
    assert run.robots == ["A", "B"]  # no made-up name among the robots
    for r in "AB":
        assert len(run.states[r]) == N and len(run.telemetry[r]) == N
    assert result["stats"].rejected >= FAKES  # each made-up name's data refused, counted
    refused = [e for e in run.events if e["event"] == "rejected"]
    assert refused and all(e["robot"] == "" for e in refused)
    alive = {e["robot"] for e in run.events if e["event"] == "alive"}
    # Tokens are recorded as events (bounded: the config's robots, or the first names seen)
    # and make no robot.
    assert len(alive) <= (2 if with_config else MAX_NAMES)
