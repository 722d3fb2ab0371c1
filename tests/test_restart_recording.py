"""A leader process killed and started again mid-run, through a live router, with the real
follower and recorder: the recording holds both of its runs (the second numbered from 0
again, from its configured pose), and ``swarm analyze`` reads a restart, not a second sender:
a note says when, the ticks are counted run by run, and nothing is contested."""

from __future__ import annotations

import time

import pytest
from _processes import Procs, wait_alive

from swarm.analysis.analyze import analyze
from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.record.reader import read_run
from swarm.wire.messages import Start, encode
from tests.test_node_inprocess import PAIR

DURATION = 10.0
KILL_AT = 2.0  # s of run time


def _announce(session, epoch: float, until: float) -> None:
    """Put the run's Start until Unix time ``until`` (a robot started late hears it too)."""
    while time.time() < until:
        session.put(keys.start_key("pair"), encode(Start("pair", epoch)))
        time.sleep(0.1)


@pytest.mark.slow
def test_a_restarted_leader_is_a_restart_in_the_analysis_not_a_contest(tmp_path):
    config_file = tmp_path / "pair.toml"
    config_file.write_text(PAIR.format(duration=DURATION))
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs(tmp_path)
    try:
        procs.formation(config_file, "pair", ["r1", "r2"], ep)
        with open_session(zenoh_config("client", connect=[ep])) as starter:
            wait_alive(starter, ["r1", "r2", ".recorder"])
            epoch = time.time() + 0.5
            _announce(starter, epoch, epoch + 1.0)
            time.sleep(max(0.0, epoch + KILL_AT - time.time()))
            procs.procs["r1"].terminate()
            first_exit = procs.wait("r1", 15)
            # Told the run's epoch as an operator would: a start signal is taken only within
            # 5 s of its epoch, and a new process may take longer than that to come up.
            procs.start("r1-again", "robot", str(config_file), "--id", "r1", "--connect", ep,
                        "--epoch", repr(epoch))
        codes = {n: procs.wait(n, DURATION + 30) for n in ("r1-again", "r2")}
        time.sleep(0.5)
        procs.procs["recorder"].terminate()
        codes["recorder"] = procs.wait("recorder", 15)
    finally:
        procs.stop()
    assert first_exit == 0 and codes == {"r1-again": 0, "r2": 0, "recorder": 0}, \
        [procs.log(n) for n in ("r1", "r1-again", "r2", "recorder")]
    r1 = read_run(tmp_path / "run.mcap").states["r1"]
    back = r1.t > KILL_AT + 0.1
    assert back.any() and r1.seq[back].min() == 0, "the second run numbers from 0 again"
    result = analyze(tmp_path / "run.mcap")
    restarted = [n for n in result.notes if n.startswith("r1 restarted at ")]
    contested = [n for n in result.notes if "contested" in n]
    print("\n" + "\n".join(result.notes))
    assert len(restarted) == 1 and not contested, result.notes
    assert not any("more than one sender" in n for n in result.notes), result.notes
    assert not any(n.startswith("r1 ran at") for n in result.notes), result.notes  # its wait
    assert result.loops["r1"]["restarts"] == 1, result.loops
    # What the follower did about it, from its telemetry: the probation and the stream taken.
    assert any(n.startswith("r2 refused ") and "on probation 1 time " in n
               and "again 1 time" in n for n in result.notes), result.notes
    at = float(restarted[0].split(" at ")[1].split(" s")[0])
    assert KILL_AT < at < DURATION, restarted
    # States counted run by run: r1's second run is not taken for its first run's numbers
    # again, so the link's states sent are both runs' (more than r1's distinct numbers).
    (link,) = result.reports[0].links
    distinct = len(set(r1.seq.tolist()))
    print(f"r1 sent {link.sent} states to r2 ({distinct} distinct numbers), "
          f"{link.delivered} delivered, loss {link.loss:.3f}")
    assert link.sent > distinct + 100 and 0.0 <= link.loss <= 0.2, (link.sent, distinct)
    assert not result.doc["diverged"], result.notes
