"""The swarm in separate network stacks: the router, each robot and the
operator (recorder, starter) in network namespaces of their own on one bridge, robots
reaching the router by its address, faults injected with nftables on the bridge or with
signals; outcomes read from the recording and its analysis.

The first tests check the harness itself (addresses, cleanup, nftables rules) in a second or
two; the scenario tests are slow (20-35 s of formation each). Skipped where namespaces cannot
be made (not root, no ``ip``), failed instead under ``CI=true`` (tests/netlab.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from swarm.lab.filter import Filter
from swarm.lab.netns import PREFIX, NetLab
from swarm.lab.verdicts import RECONVERGE_WITHIN, RESUME_WITHIN
from tests.netlab import failed, require_lab, run_scenario

# One worker runs them all, one after another: a lab sweeps the namespaces of dead labs, and
# the scenarios share the addresses of one bridge (tools/test runs the suite under xdist).
pytestmark = pytest.mark.xdist_group("netlab")

SERVER = ("import socket, sys\n"
          "s = socket.socket(); s.bind(('0.0.0.0', 9000)); s.listen()\n"
          "u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); u.bind(('0.0.0.0', 9001))\n"
          "while True:\n"
          "    c, _ = s.accept(); c.sendall(b'hello'); c.close()\n")


def _run_in(net: NetLab, node: str, argv: list[str],
            check: bool = True) -> subprocess.CompletedProcess:
    """Run a short command inside ``node``'s namespace and wait for it (at most 30 s)."""
    return subprocess.run(["ip", "netns", "exec", net.nodes[node].ns, *argv], check=check,
                          capture_output=True, text=True, timeout=30)


def _connect(net: NetLab, node: str, addr: str, timeout: float = 1.0) -> bool:
    probe = (f"import socket; s = socket.create_connection(('{addr}', 9000), timeout={timeout});"
             "assert s.recv(5) == b'hello'")
    return _run_in(net, node, [sys.executable, "-c", probe], check=False).returncode == 0


def _namespaces() -> set[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


def _server(net: NetLab, node: str, tmp_path) -> subprocess.Popen:
    proc = net.spawn(node, [sys.executable, "-c", SERVER], tmp_path / "server.log")
    deadline = time.monotonic() + 10
    while not _connect(net, node, "127.0.0.1") and time.monotonic() < deadline:
        time.sleep(0.05)
    return proc


# -- the harness ----------------------------------------------------------------------------


def test_nodes_reach_each_other_by_address_and_everything_goes_on_error(tmp_path):
    require_lab()
    with pytest.raises(RuntimeError, match="on purpose"), NetLab() as net:
        a, b = net.add("router"), net.add("r1")
        assert (a.addr, b.addr) == ("10.77.0.1", "10.77.0.2")
        server = _server(net, "router", tmp_path)
        assert _connect(net, "r1", a.addr)
        # Separate stacks: the router's loopback is not the robot's.
        assert not _connect(net, "r1", "127.0.0.1", timeout=0.5)
        mine = {n.ns for n in net.nodes.values()} | {net.hub}
        assert mine <= _namespaces()
        raise RuntimeError("on purpose")
    assert server.poll() is not None  # killed with its namespace
    assert not mine & _namespaces()


def test_cuts_heal_and_loss_is_counted(tmp_path):
    require_lab()
    with NetLab() as net:
        for name in ("router", "r1", "r2"):
            net.add(name)
        _server(net, "router", tmp_path)
        nft = Filter(net)
        nft.cut("r1", "router")  # between two nodes: the third is not concerned
        assert not _connect(net, "r1", "10.77.0.1", timeout=0.5)
        assert _connect(net, "r2", "10.77.0.1")
        nft.heal("r1", "router")
        assert _connect(net, "r1", "10.77.0.1")
        nft.cut("r2")  # from everyone
        assert not _connect(net, "r2", "10.77.0.1", timeout=0.5)
        nft.heal("r2")
        assert _connect(net, "r2", "10.77.0.1")
        nft.loss("router", 1.0)  # every packet towards the router
        send = ("import socket; u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
                "for _ in range(50): u.sendto(b'x', ('10.77.0.1', 9001))")
        _run_in(net, "r1", [sys.executable, "-c", send])
        counts = nft.counters()
        assert counts["to_router_lost"].packets >= 50
        assert counts["to_router_lost"].packets == counts["to_router_seen"].packets
        assert counts["cut_r1_router"].packets > 0 and counts["cut_r2"].packets > 0


def test_a_dead_labs_namespaces_are_swept_by_the_next(tmp_path):
    require_lab()
    dead = subprocess.Popen(["true"])
    dead.wait()
    leftover = f"{PREFIX}-{dead.pid}-0-r1"
    subprocess.run(["ip", "netns", "add", leftover], check=True)
    with NetLab():
        assert leftover not in _namespaces()


# -- scenarios ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chain5(tmp_path_factory):
    """chain5 with secrets, 20 s, r5 cut off from t = 10 s to 12 s (one run, two tests)."""
    return run_scenario("chain5", tmp_path_factory.mktemp("chain5"))


@pytest.mark.slow
def test_chain5_settles_across_namespaces(chain5):
    assert chain5.ok, failed(chain5)
    fig = chain5.figures
    assert fig["secure"] and set(fig["exits"].values()) == {0}
    # Robots reach the router by its address on the bridge, with their own credentials.
    robot_file = json.loads("".join(
        ln for ln in (chain5.out / "secrets" / "r3.json5").read_text().splitlines(True)
        if not ln.startswith("//")))
    assert robot_file["connect"]["endpoints"] == ["tcp/10.77.0.1:7447"]
    for rid in ("r1", "r2", "r3", "r4", "r5"):
        command = fig["commands"][rid]
        assert f"--id {rid}" in command and "--connect tcp/10.77.0.1:7447" in command, command
        assert f"--zenoh-config {chain5.out}/secrets/{rid}.json5" in command, command
    assert "(access control)" in (chain5.out / "logs" / "router.log").read_text()
    # Every link settled, as on loopback (1.1 to 1.6 s there).
    settled = fig["settled_before_fault"]
    assert set(settled) == {"r2", "r3", "r4", "r5"}
    assert all(t is not None and t < 3.0 for t in settled.values()), settled
    for rid, loop in fig["loops"].items():
        assert loop["rate_hz"] > 97.0 and loop["missed"] < 100, (rid, loop)  # < 5 %


@pytest.mark.slow
def test_two_second_partition_of_one_follower(chain5):
    assert chain5.ok, failed(chain5)
    r5 = chain5.figures["r5"]
    # Stale once its newest data is stale_after (0.5 s) old: that data is at most a period
    # older than the cut, and the bound adds what the machine held the robot up, measured. The
    # cut took effect while nft ran (cut_took_s, from asking to the filter being in).
    took = chain5.figures["cut_took_s"]
    assert r5["stale_status"] == "stale" and r5["stale_after_s"] <= r5["stale_bound_s"], r5
    assert r5["stale_after_s"] + took >= 0.48, (r5, took)
    assert r5["stale_bound_s"] >= 0.52, r5
    assert r5["stopped_after_s"] < 2.0, r5  # braked to a stop within the cut
    assert r5["resumed_after_s"] <= RESUME_WITHIN, r5
    assert r5["reconverged_after_resume_s"] <= RECONVERGE_WITHIN, r5
    links = {k["follower"]: k for k in
             json.loads((chain5.out / "analysis" / "links.json").read_text())}
    (episode,) = links["r5"]["stale_episodes"]
    cut, heal = chain5.figures["cut"]
    assert episode["status"].startswith("stale:") and cut < episode["start"] < heal
    for other in ("r2", "r3", "r4"):  # the rest of the formation never noticed
        assert links[other]["stale_episodes"] == [], links[other]
    assert chain5.figures["cut_packets"] > 0  # nftables did drop r5's traffic


@pytest.mark.slow
@pytest.mark.serial  # loss over TCP and the ages at use are timing: alone
def test_loss_with_nftables_beside_the_in_app_loss(tmp_path):
    result = run_scenario("loss", tmp_path / "loss", p=0.2)
    assert result.ok, failed(result)
    k = result.figures["links"]
    # The same verdicts for the same sample loss: in-app and datagrams dropped by nftables.
    for f in ("r2", "r3", "r5"):
        assert k[f]["settle_time"] is not None and k[f]["episodes"] == 0, (f, k[f])
        assert max(k[f]["max_after_loss"]) < 0.05, (f, k[f])
    # Statistics recorded: the follower's own count of in-app drops, nftables' counters, and
    # the recorded loss over UDP matching nftables' within binomial noise.
    assert abs(k["r3"]["recorded_loss"] - 0.2) < 0.04 and k["r3"]["dropped_in_app"] > 300
    assert abs(k["r5"]["nft_share"] - 0.2) < 0.05 and k["r5"]["nft_dropped"] > 250
    assert abs(k["r5"]["recorded_loss_after"] - k["r5"]["nft_share"]) < 0.05, k["r5"]
    # Over TCP the drops are retransmitted, and what waits behind them is late: the age at use
    # (the scenario's verdict). Its loss is a figure: chance, from none to most of the samples.
    assert k["r4"]["nft_dropped"] > 250, k["r4"]
    assert k["r4"]["delay_p99_ms"] > k["r2"]["delay_p99_ms"], k
    assert k["r4"]["recorded_loss_after"] is not None, k["r4"]


@pytest.mark.slow
def test_a_twelve_second_partition_and_the_session_comes_back_by_itself(tmp_path):
    result = run_scenario("long-partition", tmp_path / "long")
    assert result.ok, failed(result)
    r5 = result.figures["r5"]
    # Zenoh's lease is 10 s: the router dropped r5's session, which r5 opened again.
    assert 10.0 <= r5["session_closed_after_cut_s"] <= 14.0, r5
    assert r5["session_back_after_heal_s"] <= 5.0, r5
    # It had braked: in the 12 s and more the recorder did not hear from it, it got a tenth
    # as far as its speed would have taken it, at most (a fraction of a second of its run
    # after its session reopened can be in it).
    assert r5["travel_m"] <= 0.1 * r5["coasting_distance_m"], r5
    assert r5["resumed_after_heal_s"] <= 5.0, r5
    assert r5["reconverged_after_heal_s"] is not None, r5  # before the end of the run
    assert all(t is not None for t in result.figures["settled_before_fault"].values())


@pytest.mark.slow
def test_a_router_restart_and_every_client_comes_back(tmp_path):
    result = run_scenario("router-restart", tmp_path / "restart")
    assert result.ok, failed(result)
    fig = result.figures
    assert fig["exits"]["router-before-restart"] == -9 and fig["exits"]["router"] == 0
    back = fig["session_back_after_listening_s"]
    assert set(back) == {"r1", "r2", "r3", "r4", "r5"}
    assert all(0.0 <= t <= 2.0 for t in back.values()), back  # retries every 1 s at most
    for f, per in fig["followers"].items():
        # It braked: it got no farther than its braking distance, far less than coasting.
        assert per["travel_m"] <= per["braking_distance_m"] + 0.1, (f, per)
        assert per["travel_m"] < 0.5 * per["coasting_distance_m"], (f, per)
        assert per["resumed_after_s"] <= RESUME_WITHIN, (f, per)
        assert per["reconverged_after_resume_s"] <= RECONVERGE_WITHIN, (f, per)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["mesh", "mesh-tls"])
def test_a_mesh_of_two_routers_and_a_partition_between_them(tmp_path, scenario):
    """The same verdicts with user/password and with mutual TLS between the routers, and a
    third router holding credentials of its own hears nothing of the formation."""
    result = run_scenario(scenario, tmp_path / "mesh")
    assert result.ok, failed(result)
    fig = result.figures
    assert fig["secure"], "the mesh runs with credentials and access control"
    proto = "tls" if scenario == "mesh-tls" else "tcp"
    assert fig["tls"] is (proto == "tls")
    assert f"--connect {proto}/10.77.0.1:7447" in fig["commands"]["router-b"]  # B joins A
    assert f"--connect {proto}/10.77.0.1:7447" in fig["commands"]["router-c"]  # so would C
    assert fig["outsider_heard"] == {}, fig["outsider_heard"]
    for rid, router in (("r1", "10.77.0.1"), ("r2", "10.77.0.1"), ("r3", "10.77.0.2")):
        assert f"--connect {proto}/{router}:7447" in fig["commands"][rid], fig["commands"][rid]
    settled = fig["settled_before_fault"]
    assert all(t is not None and t < 3.0 for t in settled.values()), settled
    assert fig["across"] == ["r3", "r4"]  # their leaders r1, r2 are on router A
    for f in fig["across"]:
        assert fig[f]["stale_after_s"] <= fig[f]["stale_bound_s"], (f, fig[f])
        assert fig[f]["stopped_after_s"] is not None, (f, fig[f])
        assert fig[f]["resumed_after_s"] <= RESUME_WITHIN, (f, fig[f])
        assert fig[f]["reconverged_after_resume_s"] <= RECONVERGE_WITHIN, (f, fig[f])
    assert fig["r5"]["braking_on_b"] is None, fig["r5"]  # its leaders are on its router
    assert fig["cut_packets"] > 0
