"""Robots on real Zenoh sessions inside one test process (a router session plus one client
session per robot on loopback): convergence, hostile input, stale and lost leaders."""

from __future__ import annotations

import math
import sys
import threading
import time

import msgspec
import numpy as np
import pytest
import zenoh

from swarm import config as cfg
from swarm.net import keys, teardown
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.node.clock import LATE_SHARE, Deadlines, RunClock
from swarm.node.robot import LoopStats, RobotNode
from swarm.wire.messages import State, Telemetry, decode_telemetry_batch, encode
from swarm.wire.status import Status
from tests.conftest import ROOT
from tests.timing import same_period_ages

PAIR = """
name = "pair"
duration = {duration}
rate = 100.0
d = 0.1
seed = 1

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.6"
omega = "0.2*sin(0.5*t)"

[[robots]]
id = "r2"
pose = [-1.3, 0.4, 0.3]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 2.6
[robots.link]
stale_after = 0.3
"""


class Swarm:
    """A router session and robots in threads, each robot with its own client session."""

    def __init__(self, config: cfg.Config, epoch_in: float = 0.8) -> None:
        self.config = config
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.clock = RunClock(time.time() + epoch_in)
        self.stops = {r.id: StopFlag(install=False) for r in config.robots}
        self.threads: list[threading.Thread] = []
        self.telemetry: dict[str, list[Telemetry]] = {r.id: [] for r in config.robots}
        self.loops: dict[str, LoopStats] = {}  # what each robot's run returned
        self.errors: list[BaseException] = []

    def __enter__(self) -> Swarm:
        self._router_cm = open_session(zenoh_config("router", listen=[self.endpoint]))
        self.router = self._router_cm.__enter__()
        self._sub = self.router.declare_subscriber(
            f"swarm/{self.config.name}/*/telemetry", self._on_telemetry)
        return self

    def _on_telemetry(self, sample) -> None:
        rid = keys.parse(str(sample.key_expr))[1]
        self.telemetry[rid].extend(decode_telemetry_batch(sample.payload.to_bytes(),
                                                          self.config.name, rid))

    def client(self):
        return open_session(zenoh_config("client", connect=[self.endpoint]))

    def start(self, rid: str, hold_session: threading.Event | None = None) -> None:
        def body() -> None:
            try:
                with self.client() as s:
                    self.loops[rid] = RobotNode(self.config, rid, s, self.clock,
                                                self.stops[rid]).run()
                    if hold_session is not None:
                        hold_session.wait(30)  # keep the session (and token) after the loop
            except BaseException as exc:  # noqa: BLE001 - reported by the test
                self.errors.append(exc)

        th = threading.Thread(target=body, name=rid, daemon=True)
        th.start()
        self.threads.append(th)

    def join(self, timeout: float = 60) -> None:
        for th in self.threads:
            th.join(timeout)
            assert not th.is_alive(), f"{th.name} did not finish"
        assert not self.errors, self.errors

    def __exit__(self, *exc) -> None:
        for s in self.stops.values():
            s.set()
        for th in self.threads:
            th.join(10)
        self._sub.undeclare()
        self._router_cm.__exit__(*exc)


def pair(duration: float = 8.0, **link: object) -> cfg.Config:
    c = cfg.parse_config(PAIR.format(duration=duration), "pair.toml")
    if link:
        c = cfg.with_robot(c, "r2", link=cfg.Link(**{"stale_after": 0.3, **link}))
    return c


def test_deadlines_count_missed_slots_and_late_ticks_apart():
    dt = 0.01
    d = Deadlines(dt)
    starts = [0.0, 0.0101, 0.0249, 0.0361, 0.0699, 0.0749]
    # slot:   0    1       2       3       6 (4, 5 missed)  7
    late = []
    for t in starts:
        d.catch_up(t)
        before = d.late
        d.begin(t)
        late.append(d.late > before)
        d.next()
    assert d.missed == 2 and d.k == len(starts) + 2
    # late: more than LATE_SHARE of a period after the slot run (after any skip)
    assert LATE_SHARE == 0.5
    assert late == [False, False, False, True, True, False]
    assert d.late == 2


def test_run_time_and_wall_clock_are_read_at_one_instant_while_another_thread_runs():
    # A thread that holds the interpreter 1 ms at a time preempts this one, now and then
    # between two clock reads: read naively, such a pair is a millisecond off.
    stop = threading.Event()
    hog = threading.Thread(target=lambda: [None for _ in iter(stop.is_set, True)])
    interval = sys.getswitchinterval()
    sys.setswitchinterval(0.001)
    clock = RunClock(time.time())
    hog.start()
    try:
        pairs = [clock.now_and_wall_ns() for _ in range(20_000)]
    finally:
        stop.set()
        hog.join()
        sys.setswitchinterval(interval)
    offset = np.array([now - (wall - clock.epoch * 1e9) / 1e9 for now, wall in pairs])
    assert np.ptp(offset) < 5e-5, np.ptp(offset)  # a naive read: 0.07-1.2 ms here


def tail_errors(tel: list[Telemetry], since: float) -> np.ndarray:
    return np.array([m.errors for m in tel if m.t >= since and m.errors is not None])


def test_leader_and_follower_converge_over_zenoh():
    with Swarm(pair()) as sw:
        sw.start("r1")
        sw.start("r2")
        sw.join()
        tel = sw.telemetry["r2"]
    assert len(tel) > 700  # ~100 Hz over 8 s
    e = tail_errors(tel, 5.0)
    assert np.max(np.abs(e[:, 0])) < 0.02 and np.max(np.abs(e[:, 1])) < 0.02
    last = tel[-1]
    assert last.status == Status.OK and last.leader is None and last.links["r1"].rejected == 0
    assert last.links["r1"].delivered >= 0.95 * last.links["r1"].received
    # Every robot's loop statistics travel in its telemetry, the leader's too; its last
    # message has the loop's own counts (missed slots found only when the loop ends aside).
    for rid in ("r1", "r2"):
        final, loop = sw.telemetry[rid][-1], sw.loops[rid]
        assert (final.seq + 1, final.late) == (loop.ticks, loop.late), (rid, final, loop)
        # Its rate as it measured it: what it ran, on a machine as busy as it was.
        assert final.missed <= loop.missed and final.loop_hz > 0.5 * 100.0, (rid, final, loop)


def test_follower_ticks_at_its_phase_and_uses_the_same_period():
    """The robot loop ticks at k * dt + offset (swarm.agent.phase): the follower 2 ms after
    its leader, so on loopback it mostly uses the leader's state of the same period, and the
    age of that data splits into network, queueing (none here) and phase."""
    c = pair(duration=3.0)
    with Swarm(c) as sw:
        sw.start("r1")
        sw.start("r2")
        sw.join()
        tel = sw.telemetry
    dt = c.dt
    for rid, offset in (("r1", 0.0), ("r2", 0.002)):
        t = np.array([m.t for m in tel[rid]])
        late = (t - offset) - np.round((t - offset) / dt) * dt  # s after the robot's slot
        assert 0.0 <= np.median(late) < 0.001, (rid, np.median(late))
    links = [m.links["r1"] for m in tel["r2"] if m.links["r1"].age is not None]
    # On one grid it would be a period (10 ms); phased, under half of one wherever the leader
    # had sent the period's state in time (its tick time stands for when it sent it).
    t2 = np.array([m.t for m in tel["r2"] if m.links["r1"].age is not None])
    ages, share = same_period_ages(t2, np.array([k.age for k in links]),
                                   np.array([m.t for m in tel["r1"]]), dt)
    assert share > 0.5 and np.median(ages) < dt / 2, (share, ages)
    for k in links:
        assert k.queueing == 0.0 and k.phase >= 0.0
        assert k.latency + k.queueing + k.phase == pytest.approx(k.age, abs=1e-9)


@pytest.mark.slow
def test_hostile_publisher_is_counted_and_ignored():
    c = pair(duration=8.0)
    rng = np.random.default_rng(7)
    sent = {"bad": 0}
    with Swarm(c) as sw:
        sw.start("r1")
        sw.start("r2")
        with sw.client() as evil:
            pub = evil.declare_publisher(keys.state_key(c.name, "r1"))
            time.sleep(1.2)
            good = State(c.name, "r1", 10**9, 1.0, 5.0, 5.0, 0.0, 0.0, 0.0)
            payloads = [
                rng.bytes(40),  # random bytes
                b"",
                encode(msgspec.structs.replace(good, x=math.nan)),  # NaN state
                encode(msgspec.structs.replace(good, robot="r9")),  # spoofed robot id
                encode(msgspec.structs.replace(good, formation="other")),
                msgspec.msgpack.encode({"formation": c.name, "robot": "r1"}),  # wrong schema
                msgspec.msgpack.encode([1, 2, 3]),
                encode(msgspec.structs.replace(good, seq=0)),  # goes back in sequence
                # Extreme values that would kill a follower or lock it out if they were believed.
                encode(State(c.name, "r1", 10**6, -1e308, 0.0, 0.0, 0.0, 0.0, 2.5)),
                encode(State(c.name, "r1", 10**6, 1e12, 0.0, 0.0, 0.0, 0.0, 0.0)),
                msgspec.msgpack.encode(msgspec.to_builtins(good) | {"seq": 2**64 - 1}),
            ]
            for _ in range(25):
                for p in payloads:
                    pub.put(p)
                    sent["bad"] += 1
                time.sleep(0.1)
            pub.undeclare()
        sw.join()
        tel = sw.telemetry["r2"]
    link = tel[-1].links["r1"]
    assert link.rejected == sent["bad"]
    e = tail_errors(tel, 5.0)
    assert np.max(np.abs(e)) < 0.02  # kept its formation throughout the attack's aftermath
    odd = [(round(m.t, 3), str(m.status), round(m.links["r1"].age, 3)) for m in tel
           if m.status not in (Status.OK, Status.WAITING) and "r1" in m.links]
    assert not odd, odd


@pytest.mark.slow
def test_stale_leader_makes_follower_brake_then_resume():
    """A leader that keeps its token but stops publishing (frozen) for a while, then resumes.

    The leader here is a plain session publishing r1's states on r1's key and holding r1's
    token, so the test decides when it freezes.
    """
    c = pair(duration=7.0)
    with Swarm(c) as sw:
        sw.start("r2")
        with sw.client() as s:
            token = s.liveliness().declare_token(keys.alive_key(c.name, "r1"))
            pub = s.declare_publisher(keys.state_key(c.name, "r1"))
            seq, last_before_freeze = 0, 0.0
            sw.clock.sleep_until(0.0)
            while (t := sw.clock.now()) < 6.5:
                frozen = 2.0 <= t < 4.0
                if not frozen:
                    x = 0.6 * t
                    pub.put(encode(State(c.name, "r1", seq, t, x, 0.0, 0.0, 0.6, 0.0)))
                    seq += 1
                    if t < 2.0:
                        last_before_freeze = t
                time.sleep(0.01)
            sw.join()
            token.undeclare()
            pub.undeclare()
        tel = sw.telemetry["r2"]
    stale = [m for m in tel if (m.status, m.leader) == (Status.STALE, "r1") and m.t < 4.1]
    assert stale, "follower never reported stale leader data"
    # stale_after = 0.3 s after the last sample, noticed at the next tick (10 ms) or so
    assert 0.3 <= stale[0].t - last_before_freeze <= 0.36
    assert stale[0].links["r1"].age > 0.3
    speeds = [abs(m.applied[0]) for m in stale]
    assert all(b <= a + 1e-12 for a, b in zip(speeds, speeds[1:], strict=False))
    assert speeds[-1] == 0.0  # braked to a stop within its limits
    resumed = [m for m in tel if 4.1 < m.t < 6.5]
    assert resumed and all(m.status == Status.OK and m.leader is None for m in resumed)


@pytest.mark.slow
def test_lost_leader_token_is_noticed_within_0_2_s():
    c = pair(duration=6.0)
    with Swarm(c) as sw:
        sw.start("r1")
        sw.start("r2")
        time.sleep(0.8 + 2.0)
        t_kill = sw.clock.now()
        sw.stops["r1"].set()  # ends the leader's loop and closes its session: token gone
        time.sleep(1.0)
        tel = list(sw.telemetry["r2"])
        sw.join()
    lost = [m for m in tel if (m.status, m.leader) == (Status.LOST, "r1")]
    assert lost, [(m.status, m.leader) for m in tel[-5:]]
    assert lost[0].t - t_kill < 0.2


def test_a_sample_drained_late_keeps_the_routers_arrival_time():
    """The follower's intake holds samples until its tick drains them; their arrival is the
    router's stamp, so a 0.3 s wait shows as the phase part of the age, not the network's.
    A publisher's own stamp an hour old, or one a second old (before the previous drain), is
    not believed: such a sample arrives at the drain."""
    c = pair(duration=5.0)
    with Swarm(c, epoch_in=0.0) as sw, sw.client() as follower, sw.client() as leader:
        node = RobotNode(c, "r2", follower, sw.clock, sw.stops["r2"])
        node._subscribe()
        box = node.inboxes[0]
        time.sleep(0.3)  # subscriptions reach the router
        pub = leader.declare_publisher(keys.state_key(c.name, "r1"))
        zid = sw.router.new_timestamp().to_string_rfc3339_lossy().split("/")[1]
        hour_ago = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - 3600))
        old = zenoh.Timestamp.parse_rfc3339(f"{hour_ago}/{zid}")
        # Within the 30 s any stamp may be, but before the previous drain: not believed either.
        second = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(time.time() - 1.0))
        recent = zenoh.Timestamp.parse_rfc3339(f"{second}.{int(time.time() * 1e9) % 10**9:09d}Z"
                                               f"/{zid}")
        seen = []
        for seq, stamp in ((0, None), (1, old), (2, recent)):
            sent = sw.clock.now()
            pub.put(encode(State(c.name, "r1", seq, sent, 0.0, 0.0, 0.0, 0.0, 0.0)),
                    timestamp=stamp)
            time.sleep(0.3)
            assert node._intake.drain() == 1
            now = sw.clock.now()
            assert box.pull(now).state.seq == seq
            seen.append((box.stats(now), now - sent))
        pub.undeclare()
        teardown.undeclare(node._declared, "test follower")
    (routed, waited), (forged, _), (early, _) = seen
    assert routed.latency < 0.05 and routed.phase > 0.25, routed
    assert routed.queueing == 0.0 and routed.age == pytest.approx(waited, abs=0.01)
    for stats in (forged, early):
        assert stats.latency > 0.25 and stats.phase < 0.01, stats


def test_predict_flag_reaches_the_follower():
    c = pair(duration=1.0, predict=False, latency=0.05)
    assert c.robot("r2").link.predict is False
    assert c.robot("r2").link.latency == 0.05


@pytest.mark.slow
def test_chain5_runs_over_zenoh_like_the_simulator():
    c = cfg.with_overrides(cfg.load_config(ROOT / "configs/chain5.toml"), duration=6.0)
    with Swarm(c, epoch_in=1.5) as sw:
        for r in c.robots:
            sw.start(r.id)
        sw.join()
        tel = sw.telemetry
    for r in c.followers():
        assert tel[r.id][-1].status == Status.OK, (r.id, tel[r.id][-1].status)
        e = tail_errors(tel[r.id], 4.0)
        assert np.max(np.abs(e)) < 0.05, r.id


@pytest.mark.slow
@pytest.mark.parametrize("latency", [0.1])
def test_injected_latency_shows_in_link_age(latency):
    c = pair(duration=4.0, latency=latency)
    with Swarm(c) as sw:
        sw.start("r1")
        sw.start("r2")
        sw.join()
        tel = sw.telemetry["r2"]
    ages = [m.links["r1"].age for m in tel if m.t > 1.0]
    assert latency <= np.median(ages) <= latency + 0.03
    # the injected delay is the queueing part of the age, not the network's
    queueing = [m.links["r1"].queueing for m in tel if m.t > 1.0]
    assert np.median(queueing) == pytest.approx(latency, abs=1e-6)


@pytest.mark.slow
def test_a_restarted_leader_is_followed_again_after_probation():
    """A leader process that ends and starts again: back at its configured pose, its sequence
    numbers from 0, its token declared anew. The token proves nothing, so the follower takes
    the new stream only once it has shown a robot moving within its limits (probation,
    swarm.wire.stream), then follows it."""
    from swarm.wire.stream import PROBATION_STATES, PROBATION_TIME

    c = pair(duration=6.0)
    with Swarm(c) as sw:
        sw.start("r1")
        sw.start("r2")
        sw.clock.sleep_until(2.0)
        sw.stops["r1"].set()
        next(th for th in sw.threads if th.name == "r1").join(10)
        sw.clock.sleep_until(2.5)
        sw.stops["r1"] = StopFlag(install=False)
        sw.start("r1")
        sw.join()
        tel = sw.telemetry["r2"]
    after = [m for m in tel if m.t > 2.0]
    kinds = [m.status for m in after]
    assert Status.LOST in kinds and Status.PROBATION in kinds, sorted(set(kinds))
    held = [m.t for m in after if m.status == Status.PROBATION]
    back = [m for m in after if m.status == Status.OK and m.t > held[0]]
    # on probation for PROBATION_TIME of the follower's time or a little more, then followed
    assert back and back[0].t - held[0] >= PROBATION_TIME - 2 * c.dt, (held[0], back[0].t)
    assert all(m.status == Status.OK for m in after if m.t > back[0].t + 0.5)
    link = tel[-1].links["r1"]
    assert link.resumed == 1 and link.probations == 1 and link.rejected >= PROBATION_STATES
