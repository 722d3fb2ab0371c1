"""The scripts of examples/ run as a user runs them, each with a quick setting, and say what
the package's own API says: the plotted follower's final errors are the simulator's, the
sweep's table is the sweep document's, and the live subscriber prints the states a real
robot process sends through a real router (and refuses what another robot's key forges)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest
from _processes import Procs, wait_alive

from swarm.config import load_config, with_overrides
from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.sim import sweep
from swarm.sim.engine import simulate
from swarm.sim.grid import parse_axis
from swarm.wire.messages import State, encode
from tests.conftest import ROOT

EXP1 = ROOT / "configs" / "paper" / "exp1.toml"


def example(name: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, str(ROOT / "examples" / name), *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def test_plot_error_draws_the_simulated_follower(tmp_path):
    out = tmp_path / "figs"
    run = example("plot_error.py", str(EXP1), "--out", str(out), "--duration", "3")
    assert run.returncode == 0, run.stderr
    png = out / "error-r2.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    final = simulate(with_overrides(load_config(EXP1), duration=3.0)).links[0].errors[-1]
    printed = re.search(r"final errors ([-+][\d.]+), ([-+][\d.]+)", run.stdout)
    assert printed, run.stdout
    assert [float(x) for x in printed.groups()] == pytest.approx(final, abs=1e-4)


def test_plot_error_names_a_follower_it_does_not_have(tmp_path):
    run = example("plot_error.py", str(EXP1), "--out", str(tmp_path), "--follower", "r9")
    assert run.returncode == 2
    assert run.stderr.splitlines()[-1].endswith("--follower r9: not a follower of paper-exp1 (r2)")
    assert not list(tmp_path.iterdir())


def test_sweep_prints_the_cells_of_the_sweep_document():
    axis = "robots.r2.link.latency=0,0.2"
    run = example("sweep_latency.py", str(EXP1), "--set", axis, "--seeds", "2",
                  "--duration", "4", "--workers", "1")
    assert run.returncode == 0, run.stderr
    rows = [line.split() for line in run.stdout.splitlines()[1:]]
    plan = sweep.plan(with_overrides(load_config(EXP1), duration=4.0), [parse_axis(axis)], 2)
    cells = sweep.run_sweep(plan, engine=sweep.one_by_one, workers=1)["cells"]
    assert len(rows) == len(cells) == 2
    for row, c in zip(rows, cells, strict=True):
        assert row[:2] == [str(c["params"]["robots.r2.link.latency"]), f"{c['kept']}/2"]
        assert [float(x) for x in row[2:]] == pytest.approx(
            [c["rms_tail_median"][0], c["rms_tail_p90"][0], c["rms_tail_median"][1]], abs=1e-4)


def test_sweep_refuses_a_path_the_config_has_not():
    run = example("sweep_latency.py", str(EXP1), "--set", "robots.r9.link.latency=0.1")
    assert run.returncode == 2 and "no robot 'r9'" in run.stderr.splitlines()[-1]


PAIR = """
name = "pair"
duration = 60.0
rate = 50.0
d = 0.1

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.6"
omega = "0.0"

[[robots]]
id = "r2"
pose = [-1.3, 0.4, 0.3]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 2.6
"""

WATCH_S = 4.0


@pytest.mark.slow
def test_watch_states_prints_each_live_robot_and_refuses_forgeries(tmp_path):
    config_file = tmp_path / "pair.toml"
    config_file.write_text(PAIR)
    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = Procs(tmp_path)
    try:
        procs.start("router", "router", "--listen", ep)
        for rid in ("r1", "r2"):
            procs.start(rid, "robot", str(config_file), "--id", rid, "--connect", ep,
                        "--epoch-in", "1")
        with open_session(zenoh_config("client", connect=[ep])) as session:
            wait_alive(session, ["r1", "r2"])
            env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
            watch = subprocess.Popen(
                [sys.executable, str(ROOT / "examples" / "watch_states.py"), "--connect", ep,
                 "--formation", "pair", "--duration", str(WATCH_S)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
            # r2's state on r1's key, while the watcher listens: it must not show as r1.
            forged = encode(State("pair", "r2", 1, 1.0, 99.0, 99.0, 0.0, 0.0, 0.0))
            deadline = time.monotonic() + WATCH_S + 60  # its start-up, on a busy machine
            while watch.poll() is None and time.monotonic() < deadline:
                session.put(keys.state_key("pair", "r1"), forged)
                time.sleep(0.2)
            out, err = watch.communicate(timeout=30)
        assert all(procs.procs[r].poll() is None for r in ("r1", "r2")), "a robot ended early"
    finally:
        procs.stop()
    assert watch.returncode == 0, err
    lines = {rid: [ln for ln in out.splitlines() if ln.startswith(f"{rid}: ")]
             for rid in ("r1", "r2")}
    for seen in lines.values():
        assert len(seen) >= 2, out  # a line a second, for a watch of several seconds
        seqs = [int(re.search(r"seq=(\d+)", ln)[1]) for ln in seen]
        assert seqs == sorted(seqs) and seqs[-1] > seqs[0], out
        counts = [int(re.search(r"\((\d+) states\)", ln)[1]) for ln in seen]
        assert 0 < sum(counts) <= seqs[-1] + 1, out  # each state once, none made up
    assert all(" v=+0.600 " in ln and "+99.000" not in ln for ln in lines["r1"]), out
    summary = re.search(r"pair: 2 robots seen, (\d+) payloads refused", out.splitlines()[-1])
    assert summary and int(summary[1]) >= 1, out
