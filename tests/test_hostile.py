"""Hostile input, without a network: bounds, the sequence guard, and 10,000 fuzzed payloads
through a follower's inbox and tick and through the recorder's admission.

The same payloads go through a live router to real processes in tests/test_hostile_live.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader

from swarm import config as cfg
from swarm.agent.role import FollowerRole, LeaderRole
from swarm.record.admission import Budget, Names, Seen, Throttle
from swarm.record.recorder import RecordStats, _Sink
from swarm.record.writer import RunWriter
from swarm.wire.bounds import EPOCH_FUTURE, Bounds, epoch_problem
from swarm.wire.messages import MAX_PAYLOAD, State, WireError, decode_start, decode_state, encode
from swarm.wire.sequence import CONTEST_HOLD, RESYNC, SequenceGuard
from swarm.wire.status import Status
from tests.hostile import start_payloads, state_payloads, telemetry_payloads
from tests.test_node_inprocess import PAIR

RATE = 100.0
DT = 1 / RATE


def _pair(**limits: float) -> cfg.Config:
    c = cfg.parse_config(PAIR.format(duration=30.0), "pair.toml")
    if limits:
        c = cfg.with_robot(c, "r2", limits=cfg.Limits(**limits))
    return c


class Clock:
    t = 0.0

    def now(self) -> float:
        return self.t


def _state(seq: int, t: float, robot: str = "r1", **kw: float) -> State:
    fields = dict(x=0.6 * t, y=0.0, theta=0.0, v=0.6, omega=0.0) | kw
    return State("pair", robot, seq, t, **fields)


# -- bounds ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("t, why", [
    (-1e308, "old"), (1e12, "ahead"), (4.0 - 5.01, "old"), (4.0 + 0.51, "ahead")])
def test_stamps_far_from_the_receivers_clock_are_refused(t, why):
    assert why in Bounds(rate=RATE).state(_state(0, t), now=4.0)


def test_a_real_state_passes_and_each_bound_names_its_field():
    b = Bounds.from_config(_pair(v_max=1.0, omega_max=2.0))  # r2's limits
    assert b.state(_state(400, 4.0), now=4.0) is None
    assert b.state(_state(400, 4.0), now=None) is None  # no clock: only absolute bounds
    assert "sequence" in b.state(_state(2**62, 4.0), now=4.0)
    assert "position" in b.state(_state(400, 4.0, x=2e5), now=4.0)
    assert "heading" in b.state(_state(400, 4.0, theta=7.0), now=4.0)
    assert "speed v" in b.state(_state(400, 4.0, "r2", v=1.5), now=4.0)
    assert "omega" in b.state(_state(400, 4.0, "r2", omega=-2.5), now=4.0)
    assert b.state(_state(400, 4.0, "r2", v=1.0, omega=-2.0), now=4.0) is None  # at limits
    # r1 is a leader: its bounds are its profile's (v = 0.6, |omega| <= 0.2), with a margin
    assert b.state(_state(400, 4.0, v=0.7, omega=0.25), now=4.0) is None
    assert "speed v" in b.state(_state(400, 4.0, v=0.8), now=4.0)
    assert "omega" in b.state(_state(400, 4.0, omega=0.3), now=4.0)
    assert "outside" in b.state(_state(0, 1e8), now=None)


def test_wire_form_refuses_huge_numbers_sequences_strings_and_payloads():
    good = _state(3, 1.0)
    for bad in (_state(3, 1.0, x=1e10), _state(3, -1e308), _state(3, 1.0, v=math.nan)):
        with pytest.raises(WireError, match="non-finite or out-of-range"):
            decode_state(encode(bad), "pair", "r1")
    import msgspec

    obj = msgspec.to_builtins(good)
    for field, value in (("seq", 2**64 - 1), ("seq", 2**63), ("robot", "r" * 65)):
        with pytest.raises(WireError, match="undecodable"):
            decode_state(msgspec.msgpack.encode(obj | {field: value}), "pair", "r1")
    with pytest.raises(WireError, match="exceeds"):
        decode_state(b"\x00" * (MAX_PAYLOAD + 1), "pair", "r1")
    assert decode_state(encode(good), "pair", "r1") == good


@pytest.mark.parametrize("offset", [-1e6, -5.1, EPOCH_FUTURE + 0.1, 3600.0, math.nan, 1e300])
def test_epochs_far_from_the_wall_clock_are_refused(offset):
    assert epoch_problem(1.7e9 + offset, 1.7e9) is not None


def test_epochs_near_the_wall_clock_are_taken():
    for offset in (-4.9, 0.0, 0.5, EPOCH_FUTURE - 0.1):
        assert epoch_problem(1.7e9 + offset, 1.7e9) is None


def test_start_signals_of_any_form_decode_or_raise_wire_error():
    rng = np.random.default_rng(3)
    for payload in start_payloads(rng, "pair", 1.7e9, 2000):
        try:
            start = decode_start(payload, "pair")
        except WireError:
            continue
        assert epoch_problem(start.epoch, 1.7e9) is not None  # none is near the clock


# -- the sequence guard ---------------------------------------------------------------------------


def test_guard_takes_a_stream_with_gaps_and_refuses_replays():
    g = SequenceGuard(DT)
    assert all(g.admit(k, k * DT) for k in range(10))
    assert not g.admit(5, 0.05) and not g.admit(9, 0.09)
    assert g.admit(500, 5.0)  # 4.9 s of loss: 490 periods
    assert g.generation == 0


def test_guard_refuses_jumps_larger_than_the_time_allows():
    g = SequenceGuard(DT)
    g.admit(10, 0.10)
    assert not g.admit(10 + 100, 0.11)  # 100 ticks in 10 ms
    assert not g.admit(11, 0.10)  # not later in time


def test_one_forged_sample_cannot_lock_the_real_leader_out():
    g = SequenceGuard(DT)
    for k in range(100):
        assert g.admit(k, k * DT)
    assert g.admit(150, 100 * DT + 0.5)  # plausible for its stamp: admitted once
    took = [g.admit(k, k * DT) for k in range(100, 100 + RESYNC + 5)]
    assert took == [False] * (RESYNC - 1) + [True] * 6  # back on the real stream
    assert g.generation == 1


# -- a follower's inbox and tick under fuzz -------------------------------------------------------


def test_10000_hostile_payloads_never_raise_out_of_an_inbox_or_a_tick():
    config = _pair()
    clock = Clock()
    role = FollowerRole(config, config.robot("r2"), clock)
    box = role.inboxes[0]
    rng = np.random.default_rng(11)
    leader = LeaderRole(config.robot("r1"), DT)
    sent = 0
    k = 0
    for _block in range(100):
        for _ in range(20):  # 20 real ticks, then 100 hostile payloads
            clock.t = k * DT
            box.on_payload(encode(_state(k, clock.t, v=leader.tick(clock.t, None).u[0])))
            d = role.tick(clock.t, role_pose(k))
            assert all(math.isfinite(x) for x in d.u)
            k += 1
        base = _state(k, clock.t)
        for payload in state_payloads(rng, base, 100):
            box.on_payload(payload)  # never raises (the test fails if it does)
            sent += 1
        clock.t = k * DT
        d = role.tick(clock.t, role_pose(k))
        assert all(math.isfinite(x) for x in d.u)
    assert sent == 10_000
    assert box.rejected >= 0.9 * sent
    # The real leader is followed again once the contest the forgeries raised is over.
    for _ in range(RESYNC + int(CONTEST_HOLD / DT) + 2):
        clock.t = k * DT
        box.on_payload(encode(_state(k, clock.t)))
        d = role.tick(clock.t, role_pose(k))
        k += 1
    assert d.status == "ok" and box.newest.state.seq == k - 1


def role_pose(k: int):
    from swarm.model.unicycle import Pose

    return Pose(0.6 * k * DT - 1.0, 0.0, 0.0)


def test_a_tick_that_raises_brakes_and_is_counted():
    config = _pair()
    clock = Clock()
    role = FollowerRole(config, config.robot("r2"), clock)
    box = role.inboxes[0]
    for k in range(50):
        clock.t = k * DT
        box.on_payload(encode(_state(k, clock.t)))
        d = role.tick(clock.t, role_pose(k))
    u_before = d.u

    def broken(*_a, **_k):
        raise ZeroDivisionError("injected")

    role.brain.tick = broken
    clock.t = 50 * DT
    box.on_payload(encode(_state(50, clock.t)))
    d = role.tick(clock.t, role_pose(50))
    assert d.status == Status.FAULT and role.faults == 1 and "injected" in role.last_fault
    assert abs(d.u[0]) <= abs(u_before[0]) and abs(d.u[1]) <= abs(u_before[1])


# -- the recorder's admission ---------------------------------------------------------------------


def test_seen_keeps_one_copy_per_sequence_number_and_flags_conflicts():
    s = Seen(capacity=100)
    assert [s.admit(q, 7) for q in (1, 2, 2, 1, 3)] == ["new", "new", "copy", "copy", "new"]
    assert s.admit(2, 8) == "conflict"  # another message under a kept number
    # No number, however large, makes the real ones that follow refused.
    assert s.admit(2**63 - 1, 9) == "new" and s.admit(4, 7) == "new"
    assert all(s.admit(q, 7) == "new" for q in range(1000, 1500))
    assert len(s._seen) == 100 and s.admit(1, 7) == "new"  # forgotten first in, first out


def test_throttle_writes_one_event_per_second_per_source():
    events = []
    th = Throttle(lambda ns, src, detail: events.append((ns, src, detail)))
    for i in range(10_000):  # 10 kHz for 1 s, from one source
        th.refuse(i * 100_000, "r1", f"reason {i % 2}")
    th.refuse(1_000_000_001, "r1", "again")
    th.flush(3_000_000_000, final=True)
    assert len(events) == 3
    assert events[1][2].startswith("9999 more refused") and "reason 1" in events[1][2]


def test_names_bound_made_up_robots_and_come_only_from_admitted_data():
    assert Names({"r1"}).source("evil") == "" and not Names({"r1"}).may_admit("evil")
    n = Names(None, cap=3)
    assert n.source("a") == "" and n.may_admit("a")  # looked up: not a robot until admitted
    assert [n.admit(x) for x in "abcda"] == ["a", "b", "c", "", "a"]
    assert not n.may_admit("d") and n.source("a") == "a"


def test_seen_keeps_a_few_claims_of_one_number_and_refuses_more():
    s = Seen(capacity=100, claims=3)
    assert [s.admit(5, d) for d in (1, 2, 1, 3, 4, 2)] == [
        "new", "conflict", "copy", "conflict", "crowded", "copy"]


def test_budget_holds_a_flooding_source_to_its_rate_and_leaves_the_others_theirs():
    b = Budget(200.0, burst_s=1.0)
    # 1 s of a 50 kHz flood from r2 and 100 Hz from r1, interleaved in time.
    flood = sum(b.take("r2", "state", k * 20_000) for k in range(50_000))
    honest = sum(b.take("r1", "state", k * 10_000_000) for k in range(100))
    assert 200 <= flood <= 401 and honest == 100


def test_recorder_admits_each_real_message_once_and_survives_10000_hostile_ones(tmp_path):
    config_text = PAIR.format(duration=30.0)
    out = tmp_path / "run.mcap"
    stats = RecordStats(str(out))
    rng = np.random.default_rng(5)
    epoch_ns = 1_700_000_000 * 10**9
    from swarm.agent.role import telemetry as make_telemetry

    with RunWriter(out, fsync=False) as w:
        sink = _Sink(w, "pair", epoch_ns, stats, config_text)
        config = _pair()
        role = FollowerRole(config, config.robot("r2"), Clock())
        tel = make_telemetry("pair", "r2", 0, 0.0, role.tick(0.0, role_pose(0)), role.inboxes,
                             100.0, 0)
        n_hostile = 0
        for k in range(200):
            t = k * DT
            ns = epoch_ns + int(t * 1e9) + 1000
            state = encode(_state(k, t))
            for _ in range(3):  # every real state three times: one is kept
                sink.handle(ns, 0, "swarm/pair/r1/state", state)
            # Derived from a state 30 s old: no mutation of it is plausible (a plausible forgery
            # is recorded like the real thing; only authentication keeps it out).
            batches = (state_payloads(rng, _state(k, t - 30.0), 20),
                       telemetry_payloads(rng, msgspec_replace(tel, seq=k, t=t), 20),
                       start_payloads(rng, "pair", ns / 1e9, 10))
            for key, payloads in zip(("swarm/pair/r1/state", "swarm/pair/r2/telemetry",
                                      "swarm/pair/start"), batches, strict=True):
                for p in payloads:
                    sink.handle(ns, 0, key, p)
                    n_hostile += 1
            sink.handle(ns, 0, f"swarm/pair/x{k}/state", state)  # a made-up robot
            n_hostile += 1
            sink.tick(ns)
        sink.tick(ns, final=True)
    assert n_hostile == 10_200
    topics: dict[str, list] = {}
    with open(out, "rb") as f:  # read back with the mcap library itself
        for _, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
    seqs = [m["seq"] for m in topics["swarm/pair/r1/state"]]
    assert seqs == list(range(200))  # each real state once, nothing forged
    # 23 payloads a tick on r1's key is a flood beyond its budget: copies are dropped as such
    # or, past the budget, before they are even decoded.
    assert stats.duplicates + stats.limited >= 2 * 200 and stats.limited > 0
    assert {t for t in topics if t.startswith("swarm/pair/")} <= {
        "swarm/pair/r1/state", "swarm/pair/r2/telemetry", "swarm/pair/events"}
    # 2 s of recording: about one event per second per source and kind (refused, limited,
    # conflict) plus its count, not one per payload.
    assert stats.events == len(topics["swarm/pair/events"]) <= 30, stats.events


def msgspec_replace(msg, **kw):
    import msgspec

    return msgspec.structs.replace(msg, **kw)


def test_a_forger_that_outruns_every_real_sample_is_a_contest_not_a_leader():
    # Each real state republished with seq + 40, t + 0.4 s and a pose shifted 3 m: believed,
    # it would be followed on nearly every tick. The stream is contested and the follower
    # brakes instead of following either.
    config = _pair()
    clock = Clock()
    role = FollowerRole(config, config.robot("r2"), clock)
    box = role.inboxes[0]
    statuses = []
    for k in range(400):
        clock.t = k * DT
        box.on_payload(encode(_state(k, clock.t)))
        if k >= 100:
            box.on_payload(encode(_state(k + 40, clock.t + 0.4, y=3.0)))
        d = role.tick(clock.t, role_pose(k))
        statuses.append((d.status, d.leader))
    during = statuses[110:]
    followed_forgery = sum(1 for k in range(110, 400) if box.newest is not None
                           and statuses[k] == (Status.OK, None))
    assert during.count((Status.CONTESTED, "r1")) >= 0.95 * len(during), set(during)
    assert followed_forgery <= 0.05 * len(during)
    for k in range(400, 400 + int(1.2 / DT)):  # the forger stops: back to ok within ~1 s
        clock.t = k * DT
        box.on_payload(encode(_state(k, clock.t)))
        d = role.tick(clock.t, role_pose(k))
    assert d.status == "ok"


def test_samples_before_the_run_starts_are_refused():
    config = _pair()
    clock = Clock()
    clock.t = -math.inf  # a RunClock before its start signal
    role = FollowerRole(config, config.robot("r2"), clock)
    box = role.inboxes[0]
    box.on_payload(encode(_state(10**9, 1e7)))
    assert box.rejected == 1 and "before the run" in box.last_reject
    clock.t = 0.0
    box.on_payload(encode(_state(0, 0.0)))
    assert box.received == 1


@pytest.mark.parametrize("with_config", [True, False])
def test_no_message_locks_the_recorder_out_of_the_real_ones(tmp_path, with_config):
    # Attacks on the recorder's one-copy rule: a forged state before the start
    # (t = 1e7, seq = 1e9), then one with seq = 2^63 - 1 at a plausible stamp, then another
    # message under a real sequence number. Every real state must still be recorded.
    from swarm.wire.messages import Start

    out = tmp_path / "run.mcap"
    stats = RecordStats(str(out))
    wall = 1_700_000_000.0
    with RunWriter(out, fsync=False) as w:
        sink = _Sink(w, "pair", 0, stats, PAIR.format(duration=30.0) if with_config else None)
        key = "swarm/pair/r1/state"
        sink.handle(int(wall * 1e9), 0, key, encode(_state(10**9, 1e7)))
        sink.handle(int(wall * 1e9), 0, "swarm/pair/start", encode(Start("pair", wall + 0.1)))
        epoch_ns = int((wall + 0.1) * 1e9)
        for k in range(100):
            ns = epoch_ns + int(k * DT * 1e9) + 500_000
            sink.handle(ns, 0, key, encode(_state(k, k * DT)))
            if k == 10:
                sink.handle(ns, 0, key, encode(_state(2**63 - 1, k * DT)))
            if k == 20:
                sink.handle(ns, 0, key, encode(_state(30, 0.3, x=5.0)))  # claims seq 30 first
        sink.tick(epoch_ns + 2 * 10**9, final=True)
    with open(out, "rb") as f:
        seqs = [json.loads(m.data)["seq"] for _, c, m in
                make_reader(f, validate_crcs=True).iter_messages() if c.topic == key]
    assert sorted(set(s for s in seqs if s < 100)) == list(range(100))  # nothing real lost...
    # ...and seq 30, claimed first by the forger, is kept twice: the forger's and the real one,
    # reported as a conflict (the analysis judges which is the robot)
    assert seqs.count(30) == 2 and stats.conflicts == 1
    assert 10**9 not in seqs  # refused: before the run's start
    # Without a config the rate is unknown, so an absurd number at a plausible stamp is
    # recorded (once); with it, it is refused as impossible for its stamp.
    assert (2**63 - 1 in seqs) is (not with_config)


def test_garbage_under_made_up_names_uses_up_no_budget_a_later_robot_needs(tmp_path):
    # Without a config: thousands of made-up names, each sending a payload that fails the
    # bounds, before and while a real robot starts. Budgets taken before decoding, one per
    # name, would leave the last made-up names and the real robot sharing one bucket the
    # garbage emptied. Only admitted names have budgets: every real state is recorded.
    from swarm.record.admission import BUDGET, BURST_S, DEFAULT_RATE
    from swarm.wire.messages import Start

    out = tmp_path / "run.mcap"
    stats = RecordStats(str(out))
    wall = 1_700_000_000.0
    junk = int(3 * BUDGET * DEFAULT_RATE * BURST_S)  # far beyond any one budget's burst
    with RunWriter(out, fsync=False) as w:
        sink = _Sink(w, "pair", 0, stats, None)
        sink.handle(int(wall * 1e9), 0, "swarm/pair/start", encode(Start("pair", wall + 0.1)))
        epoch_ns = int((wall + 0.1) * 1e9)
        bad = encode(_state(0, 0.0, x=math.nan))
        for i in range(junk):
            ns = epoch_ns + i * 1000  # all within a few ms: a burst
            sink.handle(ns, 0, f"swarm/pair/fake{i}/state", bad)
            if i % (junk // 100) == 0:
                k = i // (junk // 100)
                sink.handle(ns, 0, "swarm/pair/r1/state", encode(_state(k, ns / 1e9 - wall - 0.1)))
        sink.tick(epoch_ns + 2 * 10**9, final=True)
    with open(out, "rb") as f:
        seqs = [json.loads(m.data)["seq"] for _, c, m in
                make_reader(f, validate_crcs=True).iter_messages()
                if c.topic == "swarm/pair/r1/state"]
    assert sorted(seqs) == list(range(100)) and stats.limited == 0, (len(seqs), stats.limited)
    assert stats.rejected >= junk


def test_copies_of_real_samples_are_replays_not_a_rival_stream():
    # A flood of copies of the leader's newest real states (one copy each, the worst case for
    # the resync rule) must neither resynchronise nor contest the stream.
    g = SequenceGuard(DT)
    for k in range(300):
        assert g.admit(k, k * DT)
        if k:
            assert not g.admit(k - 1, (k - 1) * DT)  # the copy arrives after the next one
        assert not g.admit(k, k * DT)
    assert g.resyncs == 0 and not g.contested(3.0)


def test_a_forged_pose_the_leader_cannot_reach_is_refused_and_never_followed():
    # The live test's forgery: the next plausible numbers, 0.4 s ahead, at (5, 5) m. The
    # leader (0.6 m/s) cannot be there: refused by its motion, so the follower never acts on
    # it (an unlimited IOL follower once commanded 20 m/s on one such sample).
    from swarm.model.unicycle import step as kstep

    config = _pair()
    clock = Clock()
    role = FollowerRole(config, config.robot("r2"), clock)
    box = role.inboxes[0]
    pose = (0.0, 0.0, 0.0)
    for k in range(200):
        clock.t = k * DT
        x, y, th = pose
        box.on_payload(encode(_state(k, clock.t, x=x, y=y, theta=th)))
        if k % 25 == 0:
            box.on_payload(encode(_state(k + 40, clock.t + 0.4, x=5.0, y=5.0)))
        d = role.tick(clock.t, role_pose(k))
        assert d.status in ("ok", "waiting"), (k, d.status)
        assert box.newest.state.x != 5.0
        pose = kstep(pose, 0.6, 0.0, DT, config.d)
    assert "faster than" in box.last_reject and box.rejected == 8


def test_one_rule_says_which_statuses_brake():
    from swarm.wire import status

    for s in ("waiting", "stale", "lost", "contested", "fault"):
        assert status.is_braking(Status(s)) and status.is_braking(s)
    assert not any(status.is_braking(s) for s in ("ok", "near-singular", "non-finite-command"))
    assert not status.is_braking("stale:r1")  # a recorded label is no status
    assert not status.is_episode(Status.WAITING) and status.is_episode(Status.CONTESTED)
    assert status.label(Status.STALE, "r1") == "stale:r1" and status.label(Status.OK, None) == "ok"


def test_every_status_a_control_law_returns_is_a_status():
    from swarm.control import ll

    assert {ll.OK, ll.NEAR_SINGULAR} <= set(Status)


def test_old_recordings_give_the_status_and_its_leader_apart():
    from swarm.wire.status import from_recorded

    assert from_recorded("stale:r1", None) == ("stale", "r1")
    assert from_recorded("stale", "r1") == ("stale", "r1")
    assert from_recorded("ok", None) == ("ok", None)
    assert from_recorded("lost:", None) == ("lost", None)


def test_telemetry_carries_the_leader_beside_its_status_and_refuses_other_statuses():
    import msgspec

    from swarm.agent.role import Decision
    from swarm.agent.role import telemetry as make_telemetry
    from swarm.wire.messages import decode_telemetry_batch

    def decode_telemetry(payload: bytes, formation: str, robot: str):
        [tel] = decode_telemetry_batch(payload, formation, robot)  # one message
        return tel

    decision = Decision((0.1, 0.0), None, Status.STALE, "r1")
    tel = make_telemetry("pair", "r2", 5, 0.05, decision, [], 100.0, 2, late=3)
    back = decode_telemetry(encode(tel), "pair", "r2")
    assert (back.status, back.leader, back.missed, back.late) == (Status.STALE, "r1", 2, 3)
    assert back.status is Status.STALE
    obj = msgspec.to_builtins(tel)
    for bad in ("stale:r1", "STALE", "", "s" * 65, 5):
        with pytest.raises(WireError, match="undecodable"):
            decode_telemetry(msgspec.msgpack.encode(obj | {"status": bad}), "pair", "r2")
    with pytest.raises(WireError, match="undecodable"):
        decode_telemetry(msgspec.msgpack.encode(obj | {"leader": "r" * 65}), "pair", "r2")
    del obj["leader"], obj["late"]  # both optional on the wire
    assert decode_telemetry(msgspec.msgpack.encode(obj), "pair", "r2").leader is None
