"""Phased ticks (swarm.agent.phase): each robot's tick offset within the period from the
follow graph, and the robot loop's slots shifted by it (swarm.node.clock.Deadlines)."""

from __future__ import annotations

import math

import pytest

from swarm import config as cfg
from swarm.agent.phase import PHASE_STEP, phase_step, tick_offsets
from swarm.node.clock import Deadlines
from tests.conftest import ROOT

LEADER = """
name = "phases"
duration = 1.0
rate = {rate}
d = 0.1
seed = 0

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
omega = "0"
"""

LPHI = """
[[robots]]
id = "r{i}"
pose = [{x}, 0.2, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r{j}"
l = 1.0
phi = 3.0
"""

LL = """
[[robots]]
id = "{id}"
pose = [{x}, -1.5, 0.0]
[robots.follow]
scheme = "l-l"
leaders = ["{a}", "{b}"]
l = [{la}, {lb}]
"""


def chain(n: int, rate: float = 100.0, extra: str = "") -> cfg.Config:
    """A leader r1 and an l-phi chain r2 .. rn, each behind the one before (1 m apart)."""
    text = LEADER.format(rate=rate) + "".join(
        LPHI.format(i=i, j=i - 1, x=-(i - 1.0)) for i in range(2, n + 1))
    return cfg.parse_config(text + extra, "phases.toml")


def ms(offsets: dict[str, float]) -> dict[str, float]:
    return {rid: round(t * 1e3, 6) for rid, t in offsets.items()}


def test_a_follower_ticks_one_step_after_its_leader_down_a_chain():
    c = chain(4)
    assert PHASE_STEP == 0.002 and phase_step(c.dt) == 0.002
    assert ms(tick_offsets(c)) == {"r1": 0.0, "r2": 2.0, "r3": 4.0, "r4": 6.0}


def test_deep_chains_wrap_modulo_the_period_and_stay_one_step_behind():
    c = chain(8)  # 100 Hz: depth 5 wraps to 0, i.e. 2 ms after r5's tick at 8 ms
    offsets = tick_offsets(c)
    assert ms(offsets) == {"r1": 0.0, "r2": 2.0, "r3": 4.0, "r4": 6.0, "r5": 8.0,
                           "r6": 0.0, "r7": 2.0, "r8": 4.0}
    for r in c.followers():
        (lid,) = c.leaders_of(r)
        lag = (offsets[r.id] - offsets[lid]) % c.dt
        assert lag == pytest.approx(0.002)
        assert 0.0 <= offsets[r.id] < c.dt


def test_ll_follower_ticks_after_the_later_of_its_leaders():
    # chain5: r3 keeps l-l to r1 (depth 0) and r2 (depth 1): it ticks after r2, using r2's
    # state 2 ms old and r1's 4 ms old; each l-l follower after the deeper of its leaders.
    c = cfg.load_config(ROOT / "configs" / "chain5.toml")
    assert ms(tick_offsets(c)) == {"r1": 0.0, "r2": 2.0, "r3": 4.0, "r4": 6.0, "r5": 8.0}


def test_ll_follower_with_leaders_far_apart_takes_the_smallest_worst_lag():
    # r6 keeps l-l to r1 (offset 0) and r5 (offset 8 ms, depth 4). After r5 would be 10 ms =
    # 0: the same instant as r1, whose data would then be a whole period old. 2 ms (after r1)
    # sees r1 2 ms old and r5's state of the previous period 4 ms old.
    la, lb = math.hypot(3.0, 1.5), math.hypot(1.0, 1.5)
    c = chain(5, extra=LL.format(id="r6", x=-3.0, a="r1", b="r5", la=la, lb=lb))
    offsets = tick_offsets(c)
    assert ms(offsets)["r6"] == 2.0
    lags = [(offsets["r6"] - offsets[lid]) % c.dt for lid in ("r1", "r5")]
    assert lags == pytest.approx([0.002, 0.004])


def test_the_step_is_capped_at_half_a_period_and_zero_is_lockstep():
    c = chain(3, rate=1000.0)
    assert phase_step(c.dt) == pytest.approx(0.0005)
    assert ms(tick_offsets(c)) == {"r1": 0.0, "r2": 0.5, "r3": 0.0}  # 1 ms period: wraps
    assert set(tick_offsets(chain(5), step=0.0).values()) == {0.0}


def test_deadlines_are_shifted_by_the_offset():
    dt, off = 0.01, 0.004
    d = Deadlines(dt, off)
    assert d.slot() == pytest.approx(0.004)
    starts = [0.004, 0.0141, 0.0299, 0.0661]
    # slot:   0.004  0.014   0.024 (late) 0.064 (0.034, 0.044, 0.054 missed), not late
    late = []
    for t in starts:
        d.catch_up(t)
        before = d.late
        d.begin(t)
        late.append(d.late > before)
        assert d.next() == pytest.approx(d.k * dt + off)
    assert d.missed == 3
    assert late == [False, False, True, False]


def test_the_config_sets_the_step_and_the_paper_configs_tick_on_one_grid():
    chain5 = cfg.load_config(ROOT / "configs" / "chain5.toml")
    assert chain5.phase_step == PHASE_STEP and max(tick_offsets(chain5).values()) > 0
    for path in sorted((ROOT / "configs" / "paper").glob("*.toml")):
        paper = cfg.load_config(path)
        assert paper.phase_step == 0.0, path
        assert set(tick_offsets(paper).values()) == {0.0}, path
    wider = cfg.with_overrides(chain5, rate=50.0)
    assert tick_offsets(wider, step=0.004)["r2"] == pytest.approx(0.004)
