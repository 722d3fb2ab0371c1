"""An insider publishing beside the real robot, on its key and under its sequence numbers,
through a live router to real robot processes and the recorder: the recording keeps both
streams, and ``swarm analyze`` flags the contested interval instead of trusting whichever
claim came first, so it declares no divergence the real robots did not have."""

from __future__ import annotations

import dataclasses
import queue
import time

import msgspec
import numpy as np
import pytest
from _processes import Procs, wait_alive

from swarm import config as cfg
from swarm.analysis.analyze import analyze
from swarm.analysis.contest import contests
from swarm.analysis.recording import run_trace
from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.record.columns import RobotStates
from swarm.record.reader import read_run
from swarm.wire.messages import Start, decode_state, encode
from tests.test_node_inprocess import PAIR

DURATION = 8.0
FORGE = (2.0, 5.0)  # s of run time the insider publishes
AHEAD = 5  # ticks the forgeries run ahead of the real states: they claim each number first
OFFSET = 20.0  # m: where the forgeries put the robot


def _first_claims(s: RobotStates) -> RobotStates:
    """The states a first-claimer-wins recorder kept: per sequence number, the earliest."""
    order = np.lexsort((s.log_time, s.seq))
    first = order[np.r_[True, s.seq[order][1:] != s.seq[order][:-1]]]
    first = first[np.argsort(s.log_time[first], kind="stable")]
    return RobotStates(*(getattr(s, f.name)[first] for f in dataclasses.fields(s)))


@pytest.mark.slow
def test_an_insider_beside_the_real_robot_is_a_contested_interval_not_a_divergence(tmp_path):
    config_file = tmp_path / "pair.toml"
    text = PAIR.format(duration=DURATION)
    config_file.write_text(text)
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs(tmp_path)
    forged = 0
    try:
        procs.formation(config_file, "pair", ["r1", "r2"], ep)
        # r2's credentials: the follower's key, which no robot follows, so the real robots
        # run as they would without the insider and only the recording is attacked.
        with open_session(zenoh_config("client", connect=[ep])) as evil:
            wait_alive(evil, ["r1", "r2", ".recorder"])
            real: queue.Queue[bytes] = queue.Queue()
            mine: set[bytes] = set()
            sub = evil.declare_subscriber(keys.state_key("pair", "r2"),
                                          lambda s: real.put(s.payload.to_bytes()))
            epoch = time.time() + 0.5
            for _ in range(5):
                evil.put(keys.start_key("pair"), encode(Start("pair", epoch)))
                time.sleep(0.1)
            pub = evil.declare_publisher(keys.state_key("pair", "r2"))
            deadline = time.monotonic() + DURATION + 30
            while time.monotonic() < deadline:
                try:
                    payload = real.get(timeout=1.0)
                except queue.Empty:
                    if time.time() > epoch + DURATION + 1:
                        break
                    continue
                if payload in mine:
                    continue  # its own forgery, come back to it
                s = decode_state(payload, "pair", "r2")
                if s.t >= DURATION:
                    break
                if FORGE[0] <= s.t + AHEAD * 0.01 < FORGE[1]:
                    # Its next ticks, stamped on time, 20 m away: each claims its number
                    # before the real robot does (a recorder keeping the first claim kept
                    # these and refused the real ones).
                    fake = encode(msgspec.structs.replace(
                        s, seq=s.seq + AHEAD, t=s.t + AHEAD * 0.01, x=s.x + OFFSET))
                    mine.add(fake)
                    pub.put(fake)
                    forged += 1
            sub.undeclare()
            pub.undeclare()
        codes = {rid: procs.wait(rid, DURATION + 30) for rid in ("r1", "r2")}
        time.sleep(0.5)
        procs.procs["recorder"].terminate()
        codes["recorder"] = procs.wait("recorder", 15)
    finally:
        procs.stop()
    assert codes == {"r1": 0, "r2": 0, "recorder": 0}, [procs.log(n) for n in codes]
    assert forged >= 0.9 * (FORGE[1] - FORGE[0]) * 100, forged
    run = read_run(tmp_path / "run.mcap")
    r2 = run.states["r2"]
    # Both streams are in the recording: every real state, and the forgeries beside them.
    seqs, counts = np.unique(r2.seq, return_counts=True)
    assert np.array_equal(seqs, np.arange(len(seqs)))  # no real tick lost
    assert int(np.sum(counts == 2)) >= 0.9 * forged, (forged, np.bincount(counts))
    config = cfg.parse_config(text, "pair")
    # The baseline: a recording that kept the first claims, analysed trusting them, says the
    # formation diverged (the insider's pose is 20 m from the real follower's).
    first = dataclasses.replace(run, states={**run.states, "r2": _first_claims(r2)})
    assert run_trace(first, config).diverged
    # The analysis of what was recorded flags the interval and declares nothing there.
    result = analyze(tmp_path / "run.mcap")
    (found,) = contests("r2", r2, 1e9)  # conflicts alone, whatever the speed limit
    print(f"forged {forged} states; contested {found.start:.2f}-{found.end:.2f} s "
          f"({found.conflicts} conflicts, {found.jumps} jumps)")
    assert not result.doc["diverged"], result.notes
    contested = [n for n in result.notes if n.startswith("r2's data is contested over")]
    assert len(contested) == 1, result.notes
    a, b = (float(x) for x in contested[0].split(" over ")[1].split(" s:")[0].split("-"))
    assert abs(a - FORGE[0]) < 0.1 and abs(b - FORGE[1]) < 0.1, contested
    assert "jumps" in contested[0] and "r2 <- r1" in contested[0]
    assert any(n.startswith("the recorder recorded") and "conflicting" in n and "of r2" in n
               for n in result.notes), result.notes
    # Outside the interval the link is measured as usual: it settles, as the real robots did.
    (link,) = result.doc["links"]
    assert link["settle_time"] is not None and max(map(abs, link["max_abs"])) < 5.0, link
