"""``swarm secrets --mesh``: a mesh of real ``swarm router`` processes on loopback, each with its
file, and what crosses it: the formation's traffic between its routers, nothing to a router
that holds no credentials of the formation, and no peer-mode session under the secrets."""

from __future__ import annotations

import contextlib
import json
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from swarm.net import keys
from swarm.net.mesh import MeshRouter, check_mesh, parse_router
from swarm.net.session import free_port
from tests.conftest import ROOT
from tests.test_security import ENV, TRIO, _as, _stop, _swarm, _wait_port

F = "sec"


def read_json5(path: Path) -> dict:
    """A file ``swarm secrets`` wrote (JSON behind ``//`` comment lines) as a dict."""
    return json.loads("".join(line for line in path.read_text().splitlines(True)
                              if not line.lstrip().startswith("//")))


def _secrets(tmp: Path, out: str, mesh: list[str], tls: bool) -> subprocess.CompletedProcess:
    config = tmp / "sec.toml"
    config.write_text(TRIO)
    args = [a for m in mesh for a in ("--mesh", m)]
    return subprocess.run([sys.executable, "-m", "swarm", "secrets", str(config), "--out",
                           str(tmp / out), *args, *(["--tls"] if tls else [])],
                          cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)


def test_a_mesh_router_is_named_and_placed_or_the_error_says_why():
    assert parse_router("a=10.0.0.1", 7447) == MeshRouter("a", "10.0.0.1", 7447)
    assert parse_router("b=host.lan:7500", 7447) == MeshRouter("b", "host.lan", 7500)
    assert parse_router("c=[::1]:7501", 7447) == MeshRouter("c", "::1", 7501)
    for bad, why in (("a", "NAME=HOST"), ("A=h", "lowercase"), ("a=h:0", "not a TCP port"),
                     ("a=h:x", "not HOST or HOST:PORT"), ("a=", "NAME=HOST")):
        with pytest.raises(ValueError, match=why):
            parse_router(bad, 7447)
    a, b = MeshRouter("a", "h", 1), MeshRouter("b", "h", 2)
    for routers, robots, why in (([a], [], "at least two"), ([a, a], [], "named twice"),
                                 ([a, MeshRouter("b", "h", 1)], [], "two routers at h:1"),
                                 ([a, b], ["router-b"], "file name of a mesh router")):
        with pytest.raises(ValueError, match=why):
            check_mesh(routers, robots)


@pytest.mark.parametrize("tls", [False, True], ids=["password", "tls"])
def test_mesh_files_know_each_router_and_nothing_else(tmp_path, tls):
    r = _secrets(tmp_path, "s", ["a=127.0.0.1:7601", "b=10.1.0.2:7602"], tls)
    assert r.returncode == 0, r.stderr
    s = tmp_path / "s"
    assert not (s / "router.json5").exists()
    a, b = read_json5(s / "router-a.json5"), read_json5(s / "router-b.json5")
    proto = "tls" if tls else "tcp"
    assert a["listen"]["endpoints"] == [f"{proto}/127.0.0.1:7601"]
    assert b["listen"]["endpoints"] == [f"{proto}/0.0.0.0:7602"]  # not loopback: every address
    assert a["connect"]["endpoints"] == [] and b["connect"]["endpoints"] == [
        f"{proto}/127.0.0.1:7601"]
    robot = read_json5(s / "r2.json5")
    assert robot["connect"]["endpoints"] == [f"{proto}/127.0.0.1:7601", f"{proto}/10.1.0.2:7602"]
    for doc, other in ((a, "b"), (b, "a")):
        subject = next(x for x in doc["access_control"]["subjects"] if x["id"] == f"mesh-{other}")
        if tls:
            assert subject == {"id": f"mesh-{other}",
                               "cert_common_names": [f"swarm-router-{other}"]}
        else:
            assert subject["zids"] == [(b if other == "b" else a)["id"]]
    for path in s.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert ("without --tls" in r.stderr) is not tls
    # Generated again as one router: the mesh's files go, none lingers to open a mesh.
    r = subprocess.run([sys.executable, "-m", "swarm", "secrets", str(tmp_path / "sec.toml"),
                        "--out", str(s), *(["--tls"] if tls else [])], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert not list(s.glob("router-*")) and (s / "router.json5").exists()


class Heard:
    """States heard per robot, from a subscriber on ``swarm/<F>/*/state``."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.keys: dict[str, int] = {}

    def __call__(self, sample) -> None:
        with self.lock:
            k = str(sample.key_expr)
            self.keys[k] = self.keys.get(k, 0) + 1


@contextlib.contextmanager
def _routers(tmp: Path, files: list[Path], ports: list[int]):
    procs = [_swarm(tmp / f"{f.stem}.log", "router", "--zenoh-config", str(f)) for f in files]
    try:
        for p in ports:
            _wait_port(p)
        yield procs
    finally:
        _stop(procs)


def _put_for(session, robot: str, seconds: float) -> int:
    pub = session.declare_publisher(keys.state_key(F, robot))
    n, t_end = 0, time.monotonic() + seconds
    while time.monotonic() < t_end:
        pub.put(b"state")
        n += 1
        time.sleep(0.02)
    pub.undeclare()
    return n


@pytest.mark.slow
@pytest.mark.parametrize("tls", [False, True], ids=["password", "tls"])
def test_a_mesh_passes_the_formation_and_a_router_without_its_credentials_gets_nothing(
        tmp_path, tls):
    pa, pb, pc = free_port(), free_port(), free_port()
    r = _secrets(tmp_path, "s", [f"a=127.0.0.1:{pa}", f"b=127.0.0.1:{pb}"], tls)
    assert r.returncode == 0, r.stderr
    # The intruder: secrets of its own for the same formation, its router c aimed at a.
    r = _secrets(tmp_path, "evil", [f"a=127.0.0.1:{free_port()}", f"c=127.0.0.1:{pc}"], tls)
    assert r.returncode == 0, r.stderr
    doc = read_json5(tmp_path / "evil" / "router-c.json5")
    doc["connect"]["endpoints"] = [f"{'tls' if tls else 'tcp'}/127.0.0.1:{pa}"]
    (tmp_path / "evil" / "router-c.json5").write_text(json.dumps(doc))
    s, evil = tmp_path / "s", tmp_path / "evil"
    files = [s / "router-a.json5", s / "router-b.json5", evil / "router-c.json5"]
    proto = "tls" if tls else "tcp"
    with _routers(tmp_path, files, [pa, pb, pc]):
        time.sleep(1.0)  # b and c dial a
        on_a, on_b, on_c = Heard(), Heard(), Heard()
        with _as(s, "recorder", [f"{proto}/127.0.0.1:{pa}"]) as rec_a, \
                _as(s, "recorder", [f"{proto}/127.0.0.1:{pb}"]) as rec_b, \
                _as(evil, "recorder", [f"{proto}/127.0.0.1:{pc}"]) as rec_c, \
                _as(s, "r1", [f"{proto}/127.0.0.1:{pb}"]) as r1, \
                _as(s, "r2", [f"{proto}/127.0.0.1:{pa}"]) as r2, \
                _as(evil, "r2", [f"{proto}/127.0.0.1:{pc}"]) as fake_r2:
            subs = [rec.declare_subscriber(keys.states_glob(F), h)
                    for rec, h in ((rec_a, on_a), (rec_b, on_b), (rec_c, on_c))]
            time.sleep(1.0)
            sent = {"r1": _put_for(r1, "r1", 1.0), "r2": _put_for(r2, "r2", 1.0),
                    "fake": _put_for(fake_r2, "r2", 1.0)}
            time.sleep(0.5)
            for sub in subs:
                sub.undeclare()
    k1, k2 = keys.state_key(F, "r1"), keys.state_key(F, "r2")
    # Across the mesh both ways: r1 on b is heard on a, r2 on a is heard on b, all of it;
    # the intruder's states on c reach neither, and c hears nothing of the formation.
    assert on_a.keys.get(k1) == sent["r1"] and on_b.keys.get(k2) == sent["r2"], \
        (on_a.keys, on_b.keys, sent)
    assert on_a.keys.get(k2) == sent["r2"] and on_b.keys.get(k1) == sent["r1"]
    assert on_c.keys == {k2: sent["fake"]}, on_c.keys  # only its own
    print(f"\n{'tls' if tls else 'password'} mesh: a heard {on_a.keys}, b heard {on_b.keys}, "
          f"the intruder's router heard {on_c.keys}")


def test_peer_mode_is_refused_under_the_secrets(tmp_path):
    assert _secrets(tmp_path, "s", [], False).returncode == 0
    r = subprocess.run([sys.executable, "-m", "swarm", "robot", str(tmp_path / "sec.toml"),
                        "--id", "r1", "--mode", "peer", "--zenoh-config",
                        str(tmp_path / "s" / "r1.json5")],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "peer mode" in r.stderr and "access control" in r.stderr, \
        r.stderr
