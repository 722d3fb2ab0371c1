"""Endpoints and routers as a user gets them wrong: a malformed ``--connect`` is one line and
exit 2; a router that is not there is said at once (waiting, for which endpoint, how long),
then one line and exit 1."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

from tests.conftest import ROOT, run_swarm

CHAIN5 = str(ROOT / "configs/chain5.toml")
COMMANDS = {
    "robot": ["robot", CHAIN5, "--id", "r1"],
    "record": ["record", "--formation", "chain5", "--out", "{tmp}/x.mcap"],
    "start": ["start", CHAIN5],
}


def _args(name: str, tmp_path) -> list[str]:
    return [a.replace("{tmp}", str(tmp_path)) for a in COMMANDS[name]]


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/host:99999",
                                      "foo/127.0.0.1:7447"])
@pytest.mark.parametrize("name", [*COMMANDS, "router"])
def test_a_malformed_endpoint_is_one_line_and_exit_2(tmp_path, name, endpoint):
    args = ["router"] if name == "router" else _args(name, tmp_path)
    r = run_swarm(*args, "--connect", endpoint, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--connect {endpoint}" in lines[0], r.stderr
    assert "tcp/127.0.0.1:7447" in lines[0]  # shows the form it wants
    assert ".rs:" not in r.stderr and "Json5Err" not in r.stderr and "Traceback" not in r.stderr


def test_a_malformed_listen_endpoint_too():
    r = run_swarm("router", "--listen", "0.0.0.0:7447", timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--listen 0.0.0.0:7447" in r.stderr


def _timed_lines(p: subprocess.Popen, t0: float, into: list) -> None:
    for line in p.stderr:
        into.append((time.monotonic() - t0, line))


@pytest.mark.slow
def test_no_router_is_said_at_once_then_one_line_and_exit_1(tmp_path):
    from swarm.net.session import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nothing listens there
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    runs = {}
    for name in COMMANDS:
        t0 = time.monotonic()
        p = subprocess.Popen(
            [sys.executable, "-m", "swarm", *_args(name, tmp_path), "--connect", endpoint,
             "--connect-timeout", "4"],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines: list = []
        reader = threading.Thread(target=_timed_lines, args=(p, t0, lines))
        reader.start()
        runs[name] = p, reader, lines
    for name, (p, reader, lines) in runs.items():
        p.wait(60)
        reader.join(10)
        assert p.returncode == 1, (name, lines)
        assert len(lines) == 2, (name, lines)
        (t_wait, wait), (t_fail, fail) = lines
        assert f"waiting for a Zenoh router at {endpoint} (up to 4 s)" in wait, (name, wait)
        # Said at once (start-up of three interpreters at a time included), not after 4 s.
        assert t_fail - t_wait > 2.5, (name, lines)
        assert f"no Zenoh router answered at {endpoint} within 4 s" in fail, (name, fail)
        assert ".rs:" not in fail and "Traceback" not in fail
