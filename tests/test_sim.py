"""The simulator against the paper's experiments and analytic properties of the whole scene."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import config as cfg
from swarm.rundata.metrics import trace_document
from swarm.sim.engine import simulate
from swarm.sim.execute import run_many
from swarm.sim.sweep import Distribution, seeds
from tests.conftest import ROOT

PAPER = ROOT / "configs" / "paper"


def doc_of(c: cfg.Config) -> dict:
    return trace_document(simulate(c))


# The headline figures of docs/reproduction.md, pinned to what the code achieves (the
# simulator is deterministic): a regression of a few per cent breaks them.
@pytest.mark.parametrize("exp, settle", [(1, 2.258), (2, 1.146)])
def test_paper_law_at_1000hz_settles_and_stays(exp, settle):
    c = cfg.with_overrides(cfg.load_config(PAPER / f"exp{exp}.toml"), duration=12.0)
    assert c.rate == 1000.0 and isinstance(c.robot("r2").controller, cfg.Linearized)
    doc = doc_of(c)
    link = doc["links"][0]
    assert not doc["diverged"]
    assert link["settle_time"] == pytest.approx(settle, abs=0.01)
    assert max(abs(x) for x in link["final"]) < 1e-4
    # The paper's setting: every robot on one grid (phase_step = 0 in its config).
    assert link["rms_tail"][0] < 1e-5 and link["rms_tail"][1] < 1e-4


def test_exp2_initial_formation_matches_the_paper():
    # ERRATUM check: with y2(0) = +0.85 the initial (l, phi) is the paper's (1.04, 1.4).
    trace = simulate(cfg.with_overrides(cfg.load_config(PAPER / "exp2.toml"), duration=0.01))
    e0 = trace.links[0].errors[0]
    assert e0[0] + 1.0 == pytest.approx(1.04, abs=0.005)
    assert e0[1] + math.pi / 4 == pytest.approx(1.40, abs=0.005)


@pytest.mark.slow
def test_exp3_ekf_keeps_formation_in_100_of_100_seeds():
    """DESIGN target: 100/100 seeds, median tail RMS <= 0.03 m and <= 0.05 rad at 100 Hz."""
    c = cfg.load_config(PAPER / "exp3-ekf.toml")
    assert c.rate == 100.0 and c.robot("r2").sensor.range_noise_var == 0.2
    docs = run_many(seeds(c, 100), progress=False)
    d = Distribution.of(docs, "r2")
    assert d.runs == 100 and d.kept == 100 and d.diverged == 0
    # Measured: median (0.01155 m, 0.01058 rad), p90 (0.0193, 0.0209), max (0.0291, 0.0321).
    assert d.rms_median == pytest.approx((0.01155, 0.01058), rel=0.05)
    assert d.rms_p90 == pytest.approx((0.0193, 0.0209), rel=0.08)
    assert max(d.rms_max) < 0.035


def test_chain5_every_link_settles():
    doc = doc_of(cfg.load_config(ROOT / "configs" / "chain5.toml"))
    assert not doc["diverged"]
    assert [k["scheme"] for k in doc["links"]] == ["l-phi", "l-l", "l-l", "l-l"]
    settles = [link["settle_time"] for link in doc["links"]]
    assert settles == pytest.approx([1.07, 1.55, 1.41, 1.27], abs=0.02)
    for link in doc["links"]:  # r4: 1.4e-4 m, the ripple between its ticks 6 ms after the grid
        assert max(link["rms_tail"]) < 2e-4


def _rigid(c: cfg.Config, angle: float, dx: float, dy: float) -> cfg.Config:
    ca, sa = math.cos(angle), math.sin(angle)
    robots = []
    for r in c.robots:
        x, y, th = r.pose
        pose = (ca * x - sa * y + dx, sa * x + ca * y + dy, th + angle)
        robots.append(msgspec.structs.replace(r, pose=pose))
    return msgspec.structs.replace(c, robots=robots)


@settings(max_examples=8, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), dx=st.floats(-50, 50), dy=st.floats(-50, 50))
def test_metrics_invariant_to_the_world_frame(angle, dx, dy):
    c = cfg.with_overrides(cfg.load_config(ROOT / "configs" / "chain5.toml"), duration=6.0)
    a, b = doc_of(c), doc_of(_rigid(c, angle, dx, dy))
    for la, lb in zip(a["links"], b["links"], strict=True):
        np.testing.assert_allclose(la["rms_tail"], lb["rms_tail"], atol=1e-7)
        np.testing.assert_allclose(la["final"], lb["final"], atol=1e-7)
        assert la["settle_time"] == pytest.approx(lb["settle_time"], abs=0.011)


def test_metrics_invariant_to_the_order_of_robots_in_the_file():
    c = cfg.with_overrides(cfg.load_config(ROOT / "configs" / "chain5.toml"), duration=6.0)
    shuffled = msgspec.structs.replace(c, robots=list(reversed(c.robots)))
    a, b = doc_of(c), doc_of(shuffled)
    by_id = {k["follower"]: k for k in b["links"]}
    for link in a["links"]:
        assert link == by_id[link["follower"]]


def test_same_seed_same_run_other_seed_other_noise():
    c = cfg.with_overrides(cfg.load_config(PAPER / "exp3-ekf.toml"), duration=5.0)
    assert doc_of(c) == doc_of(c)
    assert doc_of(c) != doc_of(cfg.with_overrides(c, seed=1))


def test_divergence_stops_the_run_and_is_reported():
    c = cfg.with_overrides(cfg.load_config(PAPER / "exp2.toml"), rate=50.0)
    trace = simulate(c)
    assert trace.diverged and trace.t[-1] < c.duration
    doc = trace_document(trace)
    assert doc["diverged"] and doc["links"][0]["settle_time"] is None
