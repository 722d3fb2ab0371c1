"""An insider with r2's credentials while the real r2 is gone, in a chain r1 -> r2 -> r3 on real
Zenoh sessions: what it can make r3 do, against an honest run where r2 simply went away.

Each attack re-declares r2's liveliness token (the real r2 took its own with it) and then
publishes on r2's key: single states 4 m and 200 m away, each after a token toggle; one state
every 0.5 s stamped 0.45 s ahead, each 2 m sideways while claiming 0.5 m/s; 8 s of silence and
then a replayed stretch of r2's real motion 9 m away. In the honest run r3 notices r2 lost and
brakes to a stop; under attack it must end up within its braking distance of that, and never
report ``ok`` on a forged state.

The figures (how far r3 went off the honest run) print with ``-s``; a second honest run shows
how far two runs' stops differ without any attack.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from swarm import config as cfg
from swarm.net import keys
from swarm.net.stop import StopFlag
from swarm.wire.messages import State, decode_state, encode
from swarm.wire.status import Status, is_braking
from tests.test_node_inprocess import Swarm

pytestmark = pytest.mark.slow

CHAIN = """
name = "chain3"
duration = {duration}
rate = 100.0
d = 0.1
seed = 3

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.6"
omega = "0.2*sin(0.5*t)"

[[robots]]
id = "r2"
pose = [-0.86, 0.52, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 2.6
[robots.limits]
v_max = 2.0
omega_max = 3.0

[[robots]]
id = "r3"
pose = [-1.72, 1.04, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r2"
l = 1.0
phi = 2.6
[robots.limits]
v_max = 2.0
omega_max = 3.0
"""

GONE = 2.5  # s of run time: the real r2 stops (its session, and its token, go with it)
SHORT, LONG = 5.5, 12.0  # s: the runs of the quick attacks, and of the silence replay


def chain(duration: float) -> cfg.Config:
    return cfg.parse_config(CHAIN.format(duration=duration), "chain3.toml")


class States:
    """Every robot's published states, as the router saw them."""

    def __init__(self, sw: Swarm) -> None:
        self.by: dict[str, list[State]] = {}
        self.lock = threading.Lock()
        self._sub = sw.router.declare_subscriber("swarm/chain3/*/state", self._on)

    def _on(self, sample) -> None:
        rid = keys.parse(str(sample.key_expr))[1]
        try:
            s = decode_state(sample.payload.to_bytes(), "chain3", rid)
        except Exception:  # noqa: BLE001 - a forgery of another form: not a pose to plot
            return
        with self.lock:
            self.by.setdefault(rid, []).append(s)

    def real(self, rid: str) -> list[State]:
        with self.lock:
            return list(self.by.get(rid, []))


def _wait(sw: Swarm, t: float) -> None:
    while sw.clock.now() < t:
        time.sleep(0.005)


def _toggle(sw: Swarm, evil, r2_last: State) -> None:
    """Re-declare r2's token before each of two forged states, 4 m and 200 m away."""
    alive = keys.alive_key("chain3", "r2")
    for k, off in enumerate((4.0, 200.0)):
        token = evil.liveliness().declare_token(alive)
        time.sleep(0.2)
        t = sw.clock.now()
        seq = r2_last.seq + int((t - r2_last.t) * 100) - 1
        evil.put(keys.state_key("chain3", "r2"), encode(State(
            "chain3", "r2", seq, t, r2_last.x, r2_last.y + off, r2_last.theta, 0.5, 0.0)))
        time.sleep(0.5)
        if k == 0:
            token.undeclare()
            time.sleep(0.1)
    _wait(sw, SHORT)
    token.undeclare()


def _gap(sw: Swarm, evil, r2_last: State) -> None:
    """One state every 0.5 s, stamped 0.45 s ahead, each 2 m sideways, claiming 0.5 m/s."""
    token = evil.liveliness().declare_token(keys.alive_key("chain3", "r2"))
    time.sleep(0.2)
    x, y, th = r2_last.x, r2_last.y, r2_last.theta
    while (now := sw.clock.now()) < SHORT - 0.5:
        t = now + 0.45
        x, y = x - 2.0 * math.sin(th), y + 2.0 * math.cos(th)
        evil.put(keys.state_key("chain3", "r2"), encode(State(
            "chain3", "r2", int(t * 100) - 3, t, x, y, th, 0.5, 0.0)))
        time.sleep(0.5)
    _wait(sw, SHORT)
    token.undeclare()


def _replay(sw: Swarm, evil, r2_last: State, history: list[State]) -> None:
    """8 s of silence (with r2's token held), then half a second of r2's real states,
    re-stamped, replayed 9 m behind where it was last."""
    token = evil.liveliness().declare_token(keys.alive_key("chain3", "r2"))
    _wait(sw, r2_last.t + 8.0)
    part = [s for s in history if 1.0 <= s.t < 1.5]
    dx, dy = (r2_last.x - 9.0 * math.cos(r2_last.theta) - part[0].x,
              r2_last.y - 9.0 * math.sin(r2_last.theta) - part[0].y)
    t0, seq0 = sw.clock.now(), r2_last.seq + int(8.0 * 100)
    for s in part:
        _wait(sw, t0 + s.t - part[0].t)
        t = sw.clock.now()
        evil.put(keys.state_key("chain3", "r2"), encode(State(
            "chain3", "r2", seq0 + s.seq - part[0].seq, t, s.x + dx, s.y + dy, s.theta, s.v,
            s.omega)))
    _wait(sw, LONG)
    token.undeclare()


def run(attack: str | None, duration: float) -> tuple[list[State], list, tuple[float, int]]:
    """A chain run where r2 goes away at GONE s; r3's states and telemetry, when the attack
    began (run time, s) and the real r2's last sequence number."""
    c = chain(duration)
    with Swarm(c, epoch_in=1.0) as sw:
        seen = States(sw)
        for rid in ("r1", "r2", "r3"):
            sw.start(rid)
        _wait(sw, GONE)
        sw.stops["r2"].set()
        next(th for th in sw.threads if th.name == "r2").join(10)  # its session and token gone
        time.sleep(0.1)
        began = sw.clock.now()
        history = seen.real("r2")
        last = max(history, key=lambda s: s.seq)
        if attack is not None:
            with sw.client() as evil:
                if attack == "toggle":
                    _toggle(sw, evil, last)
                elif attack == "gap":
                    _gap(sw, evil, last)
                else:
                    _replay(sw, evil, last, history)
        sw.stops["r2"] = StopFlag(install=False)  # joined already
        sw.join()
        seen._sub.undeclare()
        return seen.real("r3"), list(sw.telemetry["r3"]), (began, last.seq)


def off_course(base: list[State], attacked: list[State], since: float) -> float:
    """The largest distance (m) of r3 under attack from where the honest run put it at the
    same run time, from ``since`` on."""
    tb = np.array([s.t for s in base])
    xb, yb = np.array([s.x for s in base]), np.array([s.y for s in base])
    out = 0.0
    for s in attacked:
        if since <= s.t <= tb[-1]:
            out = max(out, math.hypot(s.x - np.interp(s.t, tb, xb),
                                      s.y - np.interp(s.t, tb, yb)))
    return out


@pytest.fixture(scope="module")
def honest():
    return run(None, LONG)


def braking_distance(c: cfg.Config) -> float:
    lim = c.robot("r3").limits
    return lim.v_max**2 / (2 * lim.brake_decel)


@pytest.mark.parametrize("attack, duration", [(None, SHORT), ("toggle", SHORT), ("gap", SHORT),
                                              ("replay", LONG)])
def test_an_insider_cannot_steer_the_follower_of_a_robot_that_is_gone(honest, attack,
                                                                      duration):
    base, base_tel, _ = honest
    states, tel, (began, real) = run(attack, duration)
    off = off_course(base, states, GONE)
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    name = attack or "honest again"
    print(f"\n{name}: r3 {off:.3f} m off the honest run (load {' '.join(load)})")
    assert off < min(1.0, braking_distance(chain(duration))), off
    # r3 never acts on a forged state (the forger's numbers are beyond the real r2's: none is
    # ever r3's newest), nor again on the real r2's last ones (they arrived before its token
    # went): from the loss on it brakes to the end.
    forged = [m for m in tel if m.links["r2"].seq is not None and m.links["r2"].seq > real]
    assert not forged, forged[:3]  # every forged state was refused
    after = [m for m in tel if m.t >= began]
    # Braking throughout, but for one case: states the real r2 sent before it went that
    # reached r3 only after its token had (a busy machine delays data more than liveliness)
    # are r2's own data to r3, used within its staleness bound like any other.
    stale_after = chain(duration).robot("r3").link.stale_after
    acting = [m for m in after if not is_braking(m.status)]
    assert after and all(m.links["r2"].seq is not None and m.links["r2"].seq <= real
                         and m.links["r2"].age <= stale_after for m in acting), \
        sorted({(m.status, m.leader) for m in after})
    # Every refusal is counted. A forged stream's return (the replay, a run of states) is a
    # probation, in telemetry and in the status of the ticks it held; lone forged states (the
    # toggle and the gap: none continues another) are refused and no more. The honest run saw
    # neither.
    link = tel[-1].links["r2"]
    assert (link.rejected > 0) is (attack is not None), link
    ran = attack == "replay"
    assert (link.probations > 0) is ran, link
    assert (Status.PROBATION in {m.status for m in tel}) is ran
    assert link.resumed == 0
    # The honest run braked too, for its own reason: r2 was lost.
    assert {m.status for m in base_tel if m.t >= began} == {Status.LOST}
