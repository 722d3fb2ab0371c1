"""The process plan (swarm/node/plan.py): who runs, with what, waiting for whom, stopping when;
and the stop policy carried out on real processes (swarm/node/halt.py)."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from swarm import config as cfg
from swarm.cli import parser as _parser
from swarm.net.secrets import write_secrets
from swarm.node import halt, plan
from swarm.node.start import expected
from tests.conftest import ROOT

CHAIN5 = cfg.load_config(ROOT / "configs" / "chain5.toml")
CONF = "configs/chain5.toml"
ROBOTS = [r.id for r in CHAIN5.robots]


def _plan(**kw) -> tuple[plan.Process, ...]:
    return plan.plan(CHAIN5, CONF, "out/run.mcap", **kw)


def test_a_run_is_the_router_the_recorder_every_robot_and_the_starter_in_start_order():
    run = _plan()
    assert [p.name for p in run] == ["router", "recorder", *ROBOTS, "start"]
    assert [p.role for p in run] == ["router", "recorder", *["robot"] * len(ROBOTS), "starter"]
    started: set[str] = set()
    for p in run:  # each comes after everyone it waits for
        assert set(p.waits_for) <= started, p.name
        started.add(p.name)


def test_the_starter_waits_for_whom_the_start_protocol_waits_for():
    start = _plan()[-1]
    assert start.waits_for == ("recorder", *ROBOTS)
    named = {".recorder" if w == "recorder" else w for w in start.waits_for}
    assert named == expected(CHAIN5)
    assert all(p.waits_for == ("router",) for p in _plan()[1:-1])
    assert _plan()[0].waits_for == ()


def test_the_connection_goes_between_head_and_tail():
    r2 = plan.robot(CHAIN5, "r2", CONF, duration=7.5)
    assert r2.argv(["--connect", "tcp/h:1"]) == [
        "robot", CONF, "--id", "r2", "--connect", "tcp/h:1", "--duration", "7.5"]
    assert plan.robot(CHAIN5, "r2", CONF).argv() == ["robot", CONF, "--id", "r2"]
    rec = plan.recorder(CHAIN5, CONF, "x.mcap")
    assert rec.argv(["--zenoh-config", "z"]) == [
        "record", "--formation", "chain5", "--zenoh-config", "z", "--config", CONF,
        "--out", "x.mcap"]


def test_a_recorder_that_ends_itself_stops_after_the_run_or_after_a_bound():
    rec = plan.recorder(CHAIN5, CONF, "out/run.mcap", until=22.5, bound=200.0).argv()
    assert rec[-4:] == ["--until", "22.5", "--duration", "200"]
    assert _plan(record_until=22.5, record_bound=200.0)[1].argv() == rec
    alone = plan.recorder(CHAIN5, CONF, "x.mcap").argv()
    assert "--until" not in alone and "--duration" not in alone


def test_every_command_parses_as_the_swarm_command_line_reads_it():
    parser = _parser()
    for p in _plan(duration=3.0, record_until=5.0, record_bound=9.0):
        args = parser.parse_args(p.argv(["--zenoh-config", f"/s/{p.credential}",
                                         "--connect", "tcp/127.0.0.1:7447"]))
        assert args.command == p.head[0] and args.zenoh_config == f"/s/{p.credential}", p.name
        assert args.connect == ["tcp/127.0.0.1:7447"], p.name


@pytest.mark.parametrize("tls", [False, True])
def test_every_credential_is_a_file_swarm_secrets_writes(tmp_path, tls):
    written = write_secrets(tmp_path, CHAIN5.name,
                            {r.id: CHAIN5.leaders_of(r) for r in CHAIN5.robots}, tls=tls)
    names = {Path(f).name for f in written}
    for p in _plan():
        assert p.credential in names, p.name


def test_a_robot_the_config_lacks_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"^plan: formation 'chain5' has no robot 'r9'$"):
        plan.robot(CHAIN5, "r9", CONF)


def test_stop_groups_are_robots_then_recorder_and_starter_then_routers():
    groups = plan.stop_groups(reversed(_plan()))
    assert [sorted(p.name for p in g) for g in groups] == [
        sorted(ROBOTS), ["recorder", "start"], ["router"]]
    assert [p.stop_rank for g in groups for p in g][:len(ROBOTS)] == [0] * len(ROBOTS)


def test_stop_groups_of_anything_with_a_role_keep_their_order_and_skip_empty_groups():
    @dataclass
    class Proc:
        name: str
        role: str

    procs = [Proc("router-b", "router"), Proc("recorder-b", "recorder"), Proc("router", "router")]
    assert plan.stop_groups(procs) == [[procs[1]], [procs[0], procs[2]]]
    assert plan.stop_groups([]) == []
    assert plan.stop_groups(["r1", "ops"], role=lambda n: "robot" if n == "r1" else "starter") \
        == [["r1"], ["ops"]]


def test_an_unknown_role_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"^stop_groups: unknown role 'analyzer' \(one of "):
        plan.stop_groups([plan.Process("a", "analyzer", ("analyze",))])


# -- the stop policy on real processes --------------------------------------------------------

# A process that notes its SIGINT in a shared log and ends, or, with "stubborn", ignores it.
CHILD = """
import signal, sys, time
log, name, stubborn = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
def on_int(*_):
    with open(log, "a") as f:
        f.write(f"{name} {time.monotonic()}\\n")
    if not stubborn:
        sys.exit(0)
signal.signal(signal.SIGINT, on_int)
print("ready", flush=True)
time.sleep(120)
"""


def _child(log: Path, name: str, stubborn: bool = False) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(log), name, str(int(stubborn))],
                            stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert proc.stdout.readline() == "ready\n"  # its handler is in place
    return proc


@pytest.mark.parametrize("send", [halt.to_process, halt.to_group])
def test_halt_stops_group_after_group_and_kills_who_ignores_sigint(tmp_path, send):
    log, grace = tmp_path / "ints.log", 1.0
    robots = [_child(log, "r1"), _child(log, "r2", stubborn=True)]
    recorder = [_child(log, "recorder")]
    done = _child(log, "done")
    done.kill()
    done.wait()
    t0 = time.monotonic()
    killed = halt.halt([robots, [done, *recorder]], send, grace=grace)
    took = time.monotonic() - t0
    assert killed == [robots[1]]
    assert all(p.poll() is not None for p in [*robots, *recorder])
    assert robots[1].returncode == -9 and recorder[0].returncode == 0
    ints = dict(line.split() for line in log.read_text().splitlines())
    assert set(ints) == {"r1", "r2", "recorder"}
    # The recorder heard of it only once the robots' grace was over.
    assert float(ints["recorder"]) >= float(ints["r2"]) + grace - 0.05
    assert took >= grace
