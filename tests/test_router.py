"""``swarm router`` takes the shared Zenoh options a router can use (--connect, --listen,
--zenoh-config; its mode is router): two real router processes, the second connecting to the
first, pass a sample between a client of each (tests/test_mesh_secrets.py runs meshes from
``swarm secrets`` files)."""

from __future__ import annotations

import time

import pytest
from _processes import Procs

from swarm.net.session import free_port, open_session, zenoh_config
from tests.conftest import run_swarm


def _wait_line(procs: Procs, name: str, needle: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while needle not in procs.log(name):
        assert procs.procs[name].poll() is None and time.monotonic() < deadline, \
            procs.log(name)
        time.sleep(0.05)


def test_a_router_connects_to_another_and_passes_what_a_client_says(tmp_path):
    a, b = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    procs = Procs(tmp_path)
    try:
        procs.start("a", "router", "--listen", a)
        _wait_line(procs, "a", f"swarm router: listening on {a} (no access control)")
        procs.start("b", "router", "--listen", b, "--connect", a)
        _wait_line(procs, "b", f"swarm router: listening on {b} (no access control)")
        got: list[bytes] = []
        with open_session(zenoh_config("client", connect=[b])) as sub_s, \
                open_session(zenoh_config("client", connect=[a])) as pub_s:
            sub_s.declare_subscriber("swarm/test/**", lambda s: got.append(
                s.payload.to_bytes()))
            deadline = time.monotonic() + 30  # the routers link up and learn the subscriber
            while not got and time.monotonic() < deadline:
                pub_s.put("swarm/test/x", b"hello")
                time.sleep(0.2)
        assert got and set(got) == {b"hello"}
    finally:
        procs.stop()


def test_a_router_ends_after_its_duration():
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = run_swarm("router", "--listen", ep, "--duration", "1", timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stderr == f"swarm router: listening on {ep} (no access control)\n"


@pytest.mark.parametrize("args, needle", [
    (["--mode", "peer"], "unrecognized arguments: --mode peer"),  # a router is a router
    (["--connect-timeout", "3"], "unrecognized arguments: --connect-timeout 3"),
    (["--duration", "0"], "argument --duration: must be a number of seconds > 0"),
])
def test_what_a_router_does_not_take_is_one_line_and_exit_2(args, needle):
    r = run_swarm("router", *args, timeout=60)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert r.stderr.startswith(f"swarm router: error: {needle}") and \
        r.stderr.count("\n") == 1, r.stderr
