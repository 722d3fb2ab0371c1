"""Secure by default: ``swarm secrets``, a real router process enforcing them, real robot,
recorder and starter processes, and rogue Zenoh clients in this process on loopback.

Every rogue message carries a marker (``x = ROGUE_X``, a plausible position no robot of the
run reaches exactly, in a state; a far-future epoch in a start)
so that a leak would be counted wherever it arrives: at a subscriber holding the follower's
credentials, at the real follower process (its link statistics), and in the recording.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import stat
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from swarm.net import keys
from swarm.net.session import ZenohConfigError, free_port, zenoh_config
from swarm.record.reader import read_run
from swarm.wire.messages import Start, State, decode_start, encode
from tests.conftest import ROOT

TRIO = """
name = "sec"
duration = 4.0
rate = 100.0
d = 0.1
seed = 3

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
omega = "0.1"

[[robots]]
id = "r2"
pose = [-1.1, -0.2, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 3.0

[[robots]]
id = "r3"
pose = [-2.2, -0.3, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r2"
l = 1.0
phi = 3.0
"""
F = "sec"
N = 100  # rogue messages per attack
ROGUE_X = 0.123456789
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _swarm(log: Path, *args: str) -> subprocess.Popen:
    with log.open("w") as handle:
        return subprocess.Popen([sys.executable, "-m", "swarm", *args], cwd=ROOT, env=ENV,
                                stdout=handle, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def _wait_port(port: int, timeout: float = 20.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.05)
    raise AssertionError(f"router not listening on {port}")


@contextlib.contextmanager
def _router(tmp: Path, tls: bool = False):
    """``swarm secrets`` then ``swarm router`` with its router.json5; yields (dir, port)."""
    config = tmp / "sec.toml"
    config.write_text(TRIO)
    secrets, port = tmp / "secrets", free_port()
    r = subprocess.run([sys.executable, "-m", "swarm", "secrets", str(config), "--out",
                        str(secrets), "--port", str(port), *(["--tls"] if tls else [])],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    router = _swarm(tmp / "router.log", "router", "--zenoh-config", str(secrets / "router.json5"))
    try:
        _wait_port(port)
        yield secrets, port
    finally:
        _stop([router])


@contextlib.contextmanager
def _session(conf: zenoh.Config):
    session = zenoh.open(conf)
    try:
        yield session
    finally:
        session.close()


def _as(secrets: Path, who: str, connect: tuple[str, ...] | list[str] = ()):
    """A session holding ``who``'s credentials (its file from ``swarm secrets``), connecting
    where its file says or to ``connect``."""
    return _session(zenoh_config(None, connect, config_file=secrets / f"{who}.json5"))


class Counter:
    """Counts samples per key, and those that carry the rogue marker."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.all: dict[str, int] = {}
        self.rogue: dict[str, int] = {}

    def __call__(self, sample: zenoh.Sample) -> None:
        key, raw = str(sample.key_expr), sample.payload.to_bytes()
        with self.lock:
            self.all[key] = self.all.get(key, 0) + 1
            if _is_rogue(key, raw):
                self.rogue[key] = self.rogue.get(key, 0) + 1


def _is_rogue(key: str, raw: bytes) -> bool:
    if key.endswith("/start"):
        return decode_start(raw, F).epoch > time.time() + 100
    return b"\xcb" + struct.pack(">d", ROGUE_X) in raw  # msgpack float64


def _rogue_state(robot: str, seq: int) -> bytes:
    return encode(State(F, robot, seq, 0.5, ROGUE_X, 0.0, 0.0, 0.0, 0.0))


ROGUE_START = encode(Start(F, time.time() + 10_000))


# ---- the files --------------------------------------------------------------------------------


def test_secrets_are_private_complete_and_absolute(tmp_path):
    (tmp_path / "sec.toml").write_text(TRIO)
    out = tmp_path / "s"
    r = subprocess.run([sys.executable, "-m", "swarm", "secrets", str(tmp_path / "sec.toml"),
                        "--out", str(out)], cwd=ROOT, env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    names = {p.name for p in out.iterdir()}
    assert {"router.json5", "r1.json5", "r2.json5", "r3.json5", "recorder.json5",
            "start.json5", "users.txt"} == names
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    assert {stat.S_IMODE((out / n).stat().st_mode) for n in names} == {0o600}
    router = zenoh.Config.from_file(str(out / "router.json5"))
    assert json.loads(router.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    dictionary = json.loads(router.get_json("transport/auth/usrpwd/dictionary_file"))
    assert Path(dictionary).is_absolute() and Path(dictionary).exists()
    acl = json.loads(router.get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    users = (out / "users.txt").read_text().split()
    assert len(users) == 5 and len({u.split(":")[1] for u in users}) == 5  # own passwords


def test_secrets_refuse_a_reserved_robot_id(tmp_path):
    (tmp_path / "bad.toml").write_text(TRIO.replace('"r3"', '"recorder"'))
    r = subprocess.run([sys.executable, "-m", "swarm", "secrets", str(tmp_path / "bad.toml"),
                        "--out", str(tmp_path / "s")], cwd=ROOT, env=ENV, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "reserved" in r.stderr and len(r.stderr.splitlines()) == 1


def test_a_missing_or_malformed_zenoh_config_is_a_one_line_error(tmp_path):
    (tmp_path / "sec.toml").write_text(TRIO)
    (tmp_path / "bad.json5").write_text('{ mode: "client", bogus: 1 }')
    (tmp_path / "broken.json5").write_text('{ mode: "client", ')
    cfg = str(tmp_path / "sec.toml")
    commands = {
        "robot": ["robot", cfg, "--id", "r1"],
        "record": ["record", "--formation", F, "--out", str(tmp_path / "x.mcap")],
        "start": ["start", cfg],
        "router": ["router"],
    }
    procs = {}
    for name, args in commands.items():
        for f in ("missing.json5", "bad.json5", "broken.json5"):
            procs[name, f] = subprocess.Popen(
                [sys.executable, "-m", "swarm", *args, "--zenoh-config", str(tmp_path / f)],
                cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for (name, f), p in procs.items():
        _, err = p.communicate(timeout=60)
        assert p.returncode == 2, (name, f, err)
        assert len(err.strip().splitlines()) == 1 and f in err, (name, f, err)
        assert ".rs:" not in err and "Traceback" not in err, (name, f, err)


def test_a_robot_refuses_another_robots_credentials(tmp_path):
    (tmp_path / "sec.toml").write_text(TRIO)
    out = tmp_path / "s"
    assert subprocess.run([sys.executable, "-m", "swarm", "secrets", str(tmp_path / "sec.toml"),
                           "--out", str(out)], cwd=ROOT, env=ENV).returncode == 0
    r = subprocess.run([sys.executable, "-m", "swarm", "robot", str(tmp_path / "sec.toml"),
                        "--id", "r2", "--zenoh-config", str(out / "r1.json5")], cwd=ROOT,
                       env=ENV, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "credentials of robot-r1, not of robot r2" in r.stderr


# ---- the router enforcing them ------------------------------------------------------------------


def test_without_credentials_there_is_no_session(tmp_path):
    with _router(tmp_path) as (secrets, port):
        ep = f"tcp/127.0.0.1:{port}"
        with pytest.raises(zenoh.ZError):
            zenoh.open(zenoh_config("client", connect=[ep], connect_timeout=1.0))
        wrong = zenoh_config(None, config_file=secrets / "r1.json5", connect_timeout=1.0)
        wrong.insert_json5("transport/auth/usrpwd/password", '"guess"')
        with pytest.raises(zenoh.ZError):
            zenoh.open(wrong)


@pytest.mark.slow
def test_fake_liveliness_tokens_do_not_start_a_run(tmp_path):
    """With r1's credentials, tokens for the others (and the recorder) reach nobody."""
    (tmp_path / "sec.toml").write_text(TRIO)
    with _router(tmp_path) as (secrets, _), _as(secrets, "r1") as rogue:
        fakes = [rogue.liveliness().declare_token(keys.alive_key(F, r)) for r in ("r2", "r3")]
        fakes.append(rogue.liveliness().declare_token(keys.recorder_alive_key(F)))
        fakes.append(rogue.liveliness().declare_token(keys.alive_key(F, "r1")))  # its own: ok
        start = _swarm(tmp_path / "start.log", "start", str(tmp_path / "sec.toml"),
                       "--zenoh-config", str(secrets / "start.json5"), "--timeout", "4")
        assert start.wait(30) == 1
        log = (tmp_path / "start.log").read_text()
        assert "not alive after 4 s: .recorder, r2, r3" in log, log
        for t in fakes:
            t.undeclare()


def test_stolen_credentials_still_lie_about_their_own_robot(tmp_path):
    """What the ACL does not guarantee: r1's credentials may put anything on r1's keys."""
    with _router(tmp_path) as (secrets, _), _as(secrets, "r1") as rogue, \
            _as(secrets, "r2") as follower:
        got = Counter()
        sub = follower.declare_subscriber(keys.state_key(F, "r1"), got)
        time.sleep(0.3)
        for i in range(N):
            rogue.put(keys.state_key(F, "r1"), _rogue_state("r1", i))
        time.sleep(0.5)
        sub.undeclare()
        # ...but nothing else: no queryable, no query (nobody may declare or send them).
        queryable = follower.declare_queryable(
            f"{keys.PREFIX}/{F}/r2/ask", lambda q: q.reply(q.key_expr, b"answer"))
        time.sleep(0.3)
        replies = [r for r in rogue.get(f"{keys.PREFIX}/{F}/**", timeout=1.0) if r.ok]
        queryable.undeclare()
    assert got.rogue.get(keys.state_key(F, "r1")) == N
    assert replies == []


@pytest.mark.slow
def test_the_swarm_runs_and_rogues_reach_nobody(tmp_path):
    """Real router, robots, recorder and starter under the ACL, attacked during start-up and
    the run by clients holding r1's and the recorder's credentials."""
    cfg = str(tmp_path / "sec.toml")
    procs: list[subprocess.Popen] = []
    with _router(tmp_path) as (secrets, _), _as(secrets, "r1") as rogue, \
            _as(secrets, "recorder") as rogue_recorder, _as(secrets, "r3") as observer:
        seen = Counter()  # what a holder of the follower r3's credentials receives
        subs = [observer.declare_subscriber(keys.state_key(F, "r2"), seen),
                observer.declare_subscriber(keys.start_key(F), seen)]
        snoop = Counter()  # r1 may not subscribe to anything
        subs.append(rogue.declare_subscriber(keys.formation_glob(F), snoop))
        # Sent first: a rogue epoch far in the future would freeze the run if it got through.
        for _ in range(N // 10):
            rogue.put(keys.start_key(F), ROGUE_START)
        try:
            zenoh_args = lambda who: ["--zenoh-config", str(secrets / f"{who}.json5")]  # noqa: E731
            procs.append(_swarm(tmp_path / "recorder.log", "record", "--formation", F,
                                "--out", str(tmp_path / "run.mcap"), *zenoh_args("recorder")))
            for r in ("r1", "r2", "r3"):
                procs.append(_swarm(tmp_path / f"{r}.log", "robot", cfg, "--id", r,
                                    *zenoh_args(r)))
            start = _swarm(tmp_path / "start.log", "start", cfg, *zenoh_args("start"))
            t0 = time.monotonic()
            while start.poll() is None and time.monotonic() - t0 < 60:
                rogue.put(keys.start_key(F), ROGUE_START)
                time.sleep(0.1)
            assert start.wait(10) == 0, (tmp_path / "start.log").read_text()
            for i in range(N):  # during the run
                rogue.put(keys.state_key(F, "r2"), _rogue_state("r2", 10**6 + i))
                rogue.put(keys.start_key(F), ROGUE_START)
                rogue_recorder.put(keys.state_key(F, "r2"), _rogue_state("r2", 10**6 + i))
                time.sleep(0.01)
            for p in procs[1:]:
                assert p.wait(30) == 0, p.args
            procs[0].send_signal(signal.SIGINT)
            assert procs[0].wait(20) == 0
        finally:
            _stop(procs)
            for s in subs:
                s.undeclare()
    state2, start_key = keys.state_key(F, "r2"), keys.start_key(F)
    run = read_run(tmp_path / "run.mcap")
    # At a holder of the follower's credentials: the genuine data (what r2 ran, however
    # busy the machine: its ticks are its sequence numbers), no rogue sample.
    ran = max(run.states["r2"].seq) + 1
    assert ran > 100 and seen.all.get(state2, 0) >= 0.95 * ran, (seen.all, ran)
    assert seen.all.get(start_key, 0) > 0
    assert seen.rogue == {}, seen.rogue
    assert snoop.all == snoop.rogue  # r1 got only what its own session put, nothing routed
    # In the recording: the genuine epoch, no rogue state.
    assert abs(run.epoch_ns / 1e9 - time.time()) < 60
    assert ROGUE_X not in set(run.states["r2"].x)
    assert len(run.states["r2"]) <= max(run.states["r2"].seq) + 1
    # At the real follower r3: it received no more r2 states than r2 sent, and converged.
    last = run.telemetry["r3"][-1]
    assert last["links"]["r2"]["received"] <= max(run.states["r2"].seq) + 1
    for rid in ("r2", "r3"):
        e = run.telemetry[rid][-1]["errors"]
        assert abs(e[0]) < 0.05 and abs(e[1]) < 0.05, (rid, e)


@pytest.mark.slow
def test_mutual_tls_refuses_strangers_and_keys_the_acl_on_certificate_names(tmp_path):
    with _router(tmp_path, tls=True) as (secrets, port):
        with pytest.raises(ZenohConfigError, match="allows only tls"):
            zenoh_config(None, connect=[f"tcp/127.0.0.1:{port}"],
                         config_file=secrets / "r1.json5")
        with pytest.raises(zenoh.ZError):  # plain TCP
            zenoh.open(zenoh_config("client", connect=[f"tcp/127.0.0.1:{port}"],
                                    connect_timeout=1.0))
        no_cert = zenoh_config("client", connect=[f"tls/127.0.0.1:{port}"], connect_timeout=1.0)
        no_cert.insert_json5("transport/link/tls/root_ca_certificate",
                             json.dumps(str(secrets / "ca.pem")))
        with pytest.raises(zenoh.ZError):  # TLS, but no client certificate
            zenoh.open(no_cert)
        other = tmp_path / "other"  # another formation's CA, even with the same names
        assert subprocess.run([sys.executable, "-m", "swarm", "secrets", str(tmp_path / "sec.toml"),
                               "--out", str(other), "--port", str(port), "--tls"],
                              cwd=ROOT, env=ENV).returncode == 0
        with pytest.raises(zenoh.ZError):
            zenoh.open(zenoh_config(None, config_file=other / "r1.json5", connect_timeout=1.0))
        with _as(secrets, "r1") as rogue, _as(secrets, "r2") as r2, \
                _as(secrets, "r3") as observer:
            seen = Counter()
            sub = observer.declare_subscriber(keys.state_key(F, "r2"), seen)
            pub = r2.declare_publisher(keys.state_key(F, "r2"))
            time.sleep(0.5)
            for i in range(N):
                rogue.put(keys.state_key(F, "r2"), _rogue_state("r2", i))
                pub.put(encode(State(F, "r2", i, 0.01 * i, 1.0, 0.0, 0.0, 0.5, 0.0)))
            time.sleep(0.5)
            sub.undeclare()
    assert seen.all[keys.state_key(F, "r2")] == N and seen.rogue == {}


@pytest.mark.slow
def test_launch_under_mutual_tls_converges_and_leaves_no_secret_behind(tmp_path):
    """``swarm launch --tls``: per-run CA and certificates, removed when the run ends."""
    cfg = tmp_path / "sec.toml"
    cfg.write_text(TRIO)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "swarm", "launch", str(cfg), "--out", str(out),
                        "--no-live", "--tls"], cwd=ROOT, env=dict(ENV, TMPDIR=str(tmp)),
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    procs = json.loads((out / "processes.json").read_text())
    assert procs["security"] == "mutual TLS + access control"
    assert set(procs["processes"].values()) == {"exited normally"}
    assert list(tmp.iterdir()) == []  # the per-run secrets are gone
    doc = json.loads((out / "summary.json").read_text())
    assert not doc["diverged"] and all(link["settle_time"] is not None for link in doc["links"])
