"""The start protocol of every run (:mod:`swarm.node.start`) on real Zenoh sessions: a router
in this process on a free loopback port, client sessions for the robots, the recorder and the
starter; then ``swarm start`` as a user runs it, against that router, and as a program reads
it (``--json``: the start on stdout, what :meth:`swarm.lab.lab.SwarmLab.start` reads).

``swarm launch`` runs the same functions for every launch in tests/test_launch.py (its
start-up interrupted by a signal in ``test_sigterm_during_start_up_is_recorded_too``), and
docker compose's ``start`` service runs ``swarm start`` in tests/test_compose.py.
"""

from __future__ import annotations

import contextlib
import inspect
import json
import threading
import time
from collections.abc import Iterator

import pytest

from swarm import config as cfg
from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.node.launch import launch
from swarm.node.start import (
    ALIVE_TIMEOUT,
    LEAD,
    RECORDER,
    RESEND_EVERY,
    RESEND_UNTIL,
    StartSignal,
    expected,
    not_alive,
    send_start,
    wait_alive,
)
from swarm.wire.bounds import EPOCH_FUTURE, EPOCH_PAST, FUTURE, epoch_problem
from swarm.wire.messages import decode_start
from tests.conftest import ROOT, run_swarm

EXP1 = ROOT / "configs" / "paper" / "exp1.toml"  # r1 leads, r2 follows: all the protocol needs
CONFIG = cfg.load_config(EXP1)
F = CONFIG.name


class Net:
    """A router session on a free loopback port, and client sessions that close with it."""

    def __init__(self, stack: contextlib.ExitStack) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self._stack = stack
        self.held: list = []
        self.router = stack.enter_context(open_session(zenoh_config("router",
                                                                    listen=[self.endpoint])))

    def client(self):
        return self._stack.enter_context(open_session(zenoh_config("client",
                                                                   connect=[self.endpoint])))

    def tokens(self, *who: str) -> None:
        """Liveliness tokens, each from its own client session (as each process holds one),
        held until the sessions close (a token that is dropped is undeclared)."""
        self.held += [self.client().liveliness().declare_token(
            keys.recorder_alive_key(F) if w == RECORDER else keys.alive_key(F, w))
            for w in who]


@pytest.fixture
def net() -> Iterator[Net]:
    with contextlib.ExitStack() as stack:  # closes every session, the router's last
        yield Net(stack)


class Heard:
    """A subscriber callback: each Start received, with the receiver's wall clock (s)."""

    def __init__(self) -> None:
        self.got: list[tuple[float, float]] = []  # (received at, epoch)

    def __call__(self, sample) -> None:
        self.got.append((time.time(), decode_start(sample.payload.to_bytes(), F).epoch))


def test_who_must_be_alive_is_every_robot_and_the_recorder():
    assert expected(CONFIG) == {"r1", "r2", RECORDER}
    assert expected(CONFIG, recorder=False) == {"r1", "r2"}
    assert RECORDER == keys.recorder_alive_key(F).split("/")[2]
    assert not_alive({"r2", RECORDER}, 4.0) == "not alive after 4 s: .recorder, r2"


def test_the_wait_reports_who_is_missing_and_keeps_no_made_up_name(net):
    net.tokens("r1", RECORDER, "r9")  # r9 is not in the formation
    seen: list[set[str]] = []
    t0 = time.monotonic()
    missing = wait_alive(net.router, F, expected(CONFIG), timeout=1.0,
                         progress=seen.append)
    assert 1.0 <= time.monotonic() - t0 < 3.0
    assert missing == {"r2"}
    assert seen[-1] == {"r1", RECORDER}  # what launch's status line shows


def test_the_wait_ends_when_the_last_token_appears(net):
    net.tokens("r1", RECORDER)
    late = net.client()
    held = []

    def progress(alive: set[str]) -> None:
        if alive == {"r1", RECORDER} and not held:  # the last robot comes up now
            held.append(late.liveliness().declare_token(keys.alive_key(F, "r2")))

    t0 = time.monotonic()
    assert wait_alive(net.router, F, expected(CONFIG), timeout=20.0,
                      progress=progress) == set()
    assert held and time.monotonic() - t0 < 5.0


def test_a_signal_ends_the_wait_at_once(net):
    stop = StopFlag(install=False)
    threading.Timer(0.3, stop.set).start()
    t0 = time.monotonic()
    assert wait_alive(net.router, F, expected(CONFIG), timeout=30.0,
                      stop=stop) == expected(CONFIG)
    assert time.monotonic() - t0 < 2.0


def test_what_the_progress_callback_raises_ends_the_wait(net):
    def progress(alive: set[str]) -> None:
        raise RuntimeError("r2 exited during start-up")  # what launch does when a child dies

    with pytest.raises(RuntimeError, match="r2 exited"):
        wait_alive(net.router, F, expected(CONFIG), timeout=30.0, progress=progress)


def test_every_repeat_is_one_the_receivers_accept():
    # The first put is LEAD s before the epoch, the last RESEND_UNTIL s after it; a receiver
    # whose clock is FUTURE s ahead of the starter's must accept both, or it counts (robots)
    # and records (the recorder) a rejected start that nobody forged.
    epoch = 1.7e9
    assert epoch_problem(epoch, epoch - LEAD - FUTURE) is None
    assert epoch_problem(epoch, epoch + RESEND_UNTIL + FUTURE) is None
    assert LEAD + FUTURE < EPOCH_FUTURE and RESEND_UNTIL + FUTURE < EPOCH_PAST
    assert RESEND_EVERY < RESEND_UNTIL / 10  # a late subscriber waits a tenth of it at most


def test_a_subscriber_that_comes_during_the_window_gets_the_start(net):
    """The starter is a client, as ``swarm start`` is; one receiver subscribed before the
    start, one only after the epoch, one after the window closed."""
    starter, early_s, late_s, after_s = net.client(), net.client(), net.client(), net.client()
    early, late, after = Heard(), Heard(), Heard()
    early_s.declare_subscriber(keys.start_key(F), early)
    time.sleep(0.3)  # the subscription reaches the router, and the router the starter
    t0 = time.time()
    epochs: list[float] = []
    sender = threading.Thread(target=lambda: epochs.append(send_start(starter, F)))
    sender.start()
    time.sleep(LEAD + RESEND_UNTIL / 2)  # the run is under way: the window is still open
    late_s.declare_subscriber(keys.start_key(F), late)
    sender.join(LEAD + RESEND_UNTIL + 5)
    ended = time.time()
    after_s.declare_subscriber(keys.start_key(F), after)
    time.sleep(0.5)
    (epoch,) = epochs
    assert abs(epoch - (t0 + LEAD)) < 0.1
    assert LEAD + RESEND_UNTIL - 0.2 < ended - t0 < LEAD + RESEND_UNTIL + 1.0
    assert late.got, "a subscriber that came during the window got no start"
    for heard in (early, late):
        assert {e for _, e in heard.got} == {epoch}  # one epoch, repeated
        assert all(epoch_problem(e, at) is None for at, e in heard.got)
    assert late.got[0][0] > epoch  # it came after the epoch, and still got it
    windows = (LEAD + RESEND_UNTIL) / RESEND_EVERY
    assert 0.7 * windows <= len(early.got) <= windows + 2, len(early.got)
    assert after.got == []  # the window closed: nothing more is sent


def test_the_signal_puts_on_its_grid_however_often_it_is_pumped(net):
    """launch pumps every 50 ms of its live loop; ``swarm start`` sleeps until the next put."""
    got = Heard()
    net.client().declare_subscriber(keys.start_key(F), got)
    time.sleep(0.3)
    start = StartSignal(F)
    while start.pump(net.router):
        time.sleep(0.01)  # far more often than RESEND_EVERY: no burst, no extra put
    windows = (LEAD + RESEND_UNTIL) / RESEND_EVERY
    assert 0.7 * windows <= start.puts <= windows + 1, start.puts
    time.sleep(0.3)
    assert len(got.got) == start.puts


def test_swarm_start_as_a_user_runs_it(net):
    args = ["start", str(EXP1), "--connect", net.endpoint]
    heard = Heard()
    net.client().declare_subscriber(keys.start_key(F), heard)
    net.tokens("r1", RECORDER)
    r = run_swarm(*args, "--timeout", "1", timeout=60)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines()[-1] == "swarm start: error: not alive after 1 s: r2"
    assert heard.got == []  # nobody was started
    net.tokens("r2")
    r = run_swarm(*args, timeout=60)
    assert r.returncode == 0, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith(f"swarm start: {F} started at epoch "), r.stderr
    epoch = float(line.rsplit(" ", 1)[1])
    assert heard.got and all(abs(e - epoch) < 1e-3 for _, e in heard.got)
    assert len(heard.got) >= 0.7 * (LEAD + RESEND_UNTIL) / RESEND_EVERY


@pytest.mark.parametrize("recorder", [True, False])
def test_swarm_start_json_is_the_start_on_stdout(net, recorder):
    heard = Heard()
    net.client().declare_subscriber(keys.start_key(F), heard)
    net.tokens("r1", "r2", *([RECORDER] if recorder else []))
    t0 = time.time()
    r = run_swarm("start", str(EXP1), "--connect", net.endpoint, "--json", "--timeout", "30",
                  *([] if recorder else ["--no-recorder"]), timeout=60)
    assert r.returncode == 0, r.stderr
    (line,) = r.stdout.splitlines()  # one object, nothing else on stdout
    doc = json.loads(line)
    assert set(doc) == {"formation", "epoch", "robots", "recorder", "waited"}
    assert doc["formation"] == F and doc["robots"] == ["r1", "r2"]
    assert doc["recorder"] is recorder
    assert isinstance(doc["epoch"], float) and t0 < doc["epoch"] < time.time()
    assert 0 <= doc["waited"] < 30
    assert heard.got and {e for _, e in heard.got} == {doc["epoch"]}  # the epoch it sent
    human = r.stderr.strip().splitlines()[-1]  # still said for a person, on stderr
    assert human == f"swarm start: {F} started at epoch {doc['epoch']:.3f}"


def test_swarm_start_json_prints_nothing_when_the_run_is_not_started(net):
    net.tokens("r1")
    r = run_swarm("start", str(EXP1), "--connect", net.endpoint, "--json", "--timeout", "1",
                  "--no-recorder", timeout=60)
    assert r.returncode == 1 and r.stdout == "", (r.stdout, r.stderr)
    assert r.stderr.strip().splitlines()[-1] == "swarm start: error: not alive after 1 s: r2"


def test_swarm_start_waits_as_long_as_launch_by_default():
    r = run_swarm("start", "--help", timeout=60)
    assert r.returncode == 0 and f"default {ALIVE_TIMEOUT:g} s" in " ".join(r.stdout.split())
    assert inspect.signature(launch).parameters["ready_timeout"].default == ALIVE_TIMEOUT
