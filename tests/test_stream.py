"""A leader's stream judged by physics on the receiver's clock, without a network: what an
insider holding the leader's credentials can and cannot make a follower take.

The same attacks on real Zenoh sessions, in a chain of three, are in tests/test_insider.py.
"""

from __future__ import annotations

import math

import msgspec
import pytest

from swarm.agent.role import FollowerRole
from swarm.model.unicycle import Pose, step
from swarm.wire.bounds import HORIZON, Bounds
from swarm.wire.messages import State, encode
from swarm.wire.status import Status, is_braking
from swarm.wire.stream import PROBATION_STATES, PROBATION_TIME
from tests.test_hostile import DT, Clock, _pair, role_pose


class Leader:
    """r1 of the pair as it publishes: exact steps of its inputs from its configured pose."""

    def __init__(self, v: float = 0.6, omega: float = 0.0, pose=(0.0, 0.0, 0.0)) -> None:
        self.v, self.omega, self.pose, self.seq = v, omega, Pose(*pose), 0

    def state(self, t: float) -> State:
        s = State("pair", "r1", self.seq, t, *self.pose, self.v, self.omega)
        self.seq += 1
        self.pose = step(self.pose, self.v, self.omega, DT, 0.1)
        return s


def _rig():
    config = _pair()
    clock = Clock()
    role = FollowerRole(config, config.robot("r2"), clock)
    return role, role.inboxes[0], clock


def _send(box, clock, t: float, msg: State) -> None:
    clock.t = t
    box.on_payload(encode(msg))


def test_a_honest_stream_is_taken_and_its_own_path_after_a_silence_too():
    role, box, clock = _rig()
    lead = Leader()
    for k in range(100):
        _send(box, clock, k * DT, lead.state(k * DT))
    # 2 s of silence: the leader kept its inputs and is where its last state's velocities put
    # it, however far that is beyond what a second of freedom allows.
    for _ in range(200):
        lead.state(0.0)
    for k in range(300, 310):
        _send(box, clock, k * DT, msgspec_replace(lead.state(k * DT), t=k * DT))
        d = role.tick(clock.t, role_pose(k))
    assert box.rejected == 0 and d.status == Status.OK


def msgspec_replace(msg, **kw):
    import msgspec

    return msgspec.structs.replace(msg, **kw)


def test_liveliness_news_lifts_no_check():
    # The token toggle: the leader's token goes and comes back (anyone with its credentials
    # can declare it), then states 4 m and 200 m away. Before, each was taken unchecked.
    role, box, clock = _rig()
    lead = Leader()
    for k in range(100):
        _send(box, clock, k * DT, lead.state(k * DT))
    last = lead.state(1.0)
    for k, off in ((130, 4.0), (180, 200.0)):
        box.on_liveliness(False)
        box.on_liveliness(True)
        _send(box, clock, k * DT, msgspec_replace(last, seq=k, t=k * DT, y=off, v=0.5))
        d = role.tick(clock.t, role_pose(k))
        # A lone refused state is no stream coming back: no probation, but r1's own data is
        # stale by now, and the follower brakes on that.
        assert d.status == Status.STALE and d.leader == "r1", d
        assert box.newest.state.y == 0.0
    assert box.rejected == 2 and box.stats(clock.t).probations == 0


def test_data_from_before_the_token_went_is_stale_whatever_token_comes_back():
    # A token re-declared at once (the insider's) must not make the follower act again on the
    # data of the robot that went away, however fresh its stamps still are.
    role, box, clock = _rig()
    lead = Leader()
    for k in range(50):
        _send(box, clock, k * DT, lead.state(k * DT))
        role.tick(clock.t, role_pose(k))
    box.on_liveliness(False)
    assert role.tick(clock.t, role_pose(49)).status == Status.LOST
    box.on_liveliness(True)
    clock.t += DT
    d = role.tick(clock.t, role_pose(50))
    assert (d.status, d.leader) == (Status.STALE, "r1")
    _send(box, clock, clock.t, lead.state(clock.t))  # the next real state, after the news
    assert role.tick(clock.t, role_pose(50)).status == Status.OK


def test_stamps_ahead_of_their_time_buy_no_distance():
    # The gap jump: one state every 0.5 s stamped 0.45 s ahead, each 2 m sideways claiming
    # 0.5 m/s, with a leader bound of 2.3 m/s at its reference point (2 m/s, 3 rad/s).
    b = Bounds(rate=100.0, speeds={"r1": (2.0, 3.0)}, d=0.1)
    a = State("pair", "r1", 100, 1.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    jump = State("pair", "r1", 195, 1.95, 0.25, 2.0, 0.0, 0.5, 0.0)
    assert "faster than 2.3 m/s" in b.continuity(a, jump, 0.5)
    # Had the same states arrived 1 s apart (the stamps' span and more), 2 m is reachable
    # and at 1.8 m from its prediction not beyond what the claimed speed allows
    assert b.continuity(a, jump, 1.0) is None
    # ... and a robot that claims 0.5 m/s but moves 2 m in one period is refused whatever the
    # arrivals say.
    step_ = State("pair", "r1", 101, 1.01, 0.0, 2.0, 0.0, 0.5, 0.0)
    assert b.continuity(a, step_, 10.0) is not None


def test_a_long_silence_allows_no_far_jump():
    b = Bounds(rate=100.0, speeds={"r1": (2.0, 3.0)}, d=0.1)
    a = State("pair", "r1", 100, 1.0, 0.0, 0.0, 0.0, 0.6, 0.0)
    # 8 s later, 9 m behind where it was: within reach of 8 s at 2.3 m/s, but its last state's
    # velocities put it 4.8 m ahead, and a silence adds no more than HORIZON s of freedom.
    replay = State("pair", "r1", 900, 9.0, -9.0, 0.0, 0.0, 0.6, 0.0)
    assert "from where its last state's velocities put it" in b.continuity(a, replay, 8.0)
    assert b.reachable(a, replay, 8.0) is None
    ahead = State("pair", "r1", 900, 9.0, 4.8 + 2.0, 0.0, 0.0, 0.6, 0.0)
    assert b.continuity(a, ahead, 8.0) is None  # 2 m off its prediction: within HORIZON's
    assert HORIZON == 1.0


def _restart_run(box, clock, role, t0: float, origin=(0.0, 0.0, 0.0)):
    """A leader restarted at ``t0``: sequence numbers from 0, from ``origin``; the follower's
    statuses for 2 s."""
    lead = Leader(pose=origin)
    out = []
    for k in range(int(2.0 / DT)):
        t = t0 + k * DT
        _send(box, clock, t, lead.state(t))
        out.append(role.tick(t, role_pose(int(t / DT))).status)
    return out


def test_a_restarted_leader_is_followed_again_after_probation():
    role, box, clock = _rig()
    lead = Leader()
    for k in range(200):
        _send(box, clock, k * DT, lead.state(k * DT))  # 1.2 m from its configured pose
    box.on_liveliness(False)
    box.on_liveliness(True)
    statuses = _restart_run(box, clock, role, 3.0)
    n = int(math.ceil(PROBATION_TIME / DT))
    assert PROBATION_STATES <= n
    # The first state of the run is a lone refused state yet (the old data is stale); from
    # the second on, the run is a stream on probation.
    assert statuses[0] == Status.STALE and set(statuses[1:n]) == {Status.PROBATION}, statuses
    assert set(statuses[n + 1:]) == {Status.OK}, set(statuses[n + 1:])
    assert box.newest.state.seq == int(2.0 / DT) - 1 and box.stats(clock.t).resumed == 1


def test_a_consistent_stream_that_began_where_no_robot_could_be_is_never_taken():
    # The same restart, but 200 m away: a made-up robot with fresh numbers. It brakes the
    # follower for as long as it lasts and is never followed.
    role, box, clock = _rig()
    lead = Leader()
    for k in range(200):
        _send(box, clock, k * DT, lead.state(k * DT))
    statuses = _restart_run(box, clock, role, 3.0, origin=(0.0, 200.0, 0.0))
    assert all(is_braking(s) for s in statuses) and Status.OK not in statuses
    assert box.newest.state.y == 0.0 and box.stats(clock.t).resumed == 0


def test_a_stream_back_from_a_long_silence_within_reach_is_taken_after_probation():
    # A partition: the leader turned while unseen and comes back 1.5 m off its prediction,
    # 4 s later: nothing a robot of its bounds could not do, but far beyond HORIZON's
    # freedom. Probation, then followed.
    role, box, clock = _rig()
    lead = Leader()
    for k in range(100):
        _send(box, clock, k * DT, lead.state(k * DT))
    back = Leader(pose=(0.6 * 5.0, 1.5, 0.0))
    back.seq = 500
    statuses = []
    for k in range(500, 500 + int(1.5 / DT)):
        _send(box, clock, k * DT, back.state(k * DT))
        statuses.append(role.tick(clock.t, role_pose(k)).status)
    assert statuses[:2] == [Status.STALE, Status.PROBATION] and statuses[-1] == Status.OK
    assert box.stats(clock.t).probations == 1 and box.stats(clock.t).resumed == 1


def test_a_forger_under_the_real_numbers_is_a_contest_whichever_comes_first():
    # An insider sends each state just before the real one, with its pose but its own
    # velocities: one number, two states. The follower brakes while it goes on and follows
    # the real leader again after it stops.
    role, box, clock = _rig()
    lead = Leader()
    statuses = []
    for k in range(400):
        t = k * DT
        real = lead.state(t)
        if 100 <= k < 200 and k % 2 == 0:
            clock.t = t
            box.on_payload(encode(msgspec.structs.replace(real, v=0.7, omega=0.1)))
        _send(box, clock, t, real)
        statuses.append(role.tick(t, role_pose(k)).status)
    assert set(statuses[101:200]) == {Status.CONTESTED}
    assert statuses[-1] == Status.OK


def test_a_fake_restart_beside_the_live_stream_never_takes_it_over():
    # An insider replays a restart (fresh numbers from the configured pose, at rest) while the
    # real leader goes on 1.8 m away: a contest, never the stream; the real one is followed
    # again once it stops, and never locked out.
    role, box, clock = _rig()
    lead, fake = Leader(), Leader(v=0.0)
    statuses = []
    for k in range(600):
        t = k * DT
        _send(box, clock, t, lead.state(t))
        if 300 <= k < 450:
            box.on_payload(encode(fake.state(t)))
        statuses.append(role.tick(t, role_pose(k)).status)
    assert set(statuses[310:450]) == {Status.CONTESTED}
    assert box.stats(clock.t).resumed == 0 and box.newest.state.x > 1.0
    assert statuses[-1] == Status.OK


@pytest.mark.parametrize("hold", [0.0, 0.3])
def test_a_rival_beside_the_live_stream_is_a_contest_it_never_wins(hold):
    # An insider beside the real leader, 3 m away, consistent in itself: the follower brakes
    # while both run and the rival never becomes the stream; once it stops, the real one is
    # followed again.
    role, box, clock = _rig()
    lead, rival = Leader(), Leader(pose=(0.0, 3.0, 0.0))
    rival.seq = 100 + round(hold / DT)  # plausible numbers for its stamps
    statuses = []
    for k in range(400):
        t = k * DT
        _send(box, clock, t, lead.state(t))
        if 100 <= k < 300:
            box.on_payload(encode(rival.state(t + hold)))  # stamped ahead, arrived now
        statuses.append(role.tick(t, role_pose(k)).status)
    assert set(statuses[110:300]) == {Status.CONTESTED}
    assert box.newest.state.y == 0.0 and box.stats(clock.t).resumed == 0
    assert statuses[-1] == Status.OK
