"""Foxglove channels: transforms and scene entities that match the robots' true poses."""

from __future__ import annotations

import itertools
import json
import math

import pytest
from mcap.reader import make_reader

from swarm import config as cfg
from swarm.cli.sim import record_simulation
from swarm.model.geometry import l_phi
from swarm.model.unicycle import Pose
from swarm.record.foxglove import SCENE_TOPIC, TF_TOPIC, TRAIL_STEP, FoxgloveTap, desired_slot
from tests.conftest import ROOT

CHAIN5 = ROOT / "configs" / "chain5.toml"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("fox") / "run.mcap"
    c = cfg.with_overrides(cfg.load_config(CHAIN5), duration=8.0)
    record_simulation(c, path, CHAIN5.read_text())
    msgs: dict[str, list] = {}
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages():
            msgs.setdefault(channel.topic, []).append((schema.name, m.log_time,
                                                       json.loads(m.data)))
    return c, msgs


def test_transforms_follow_the_recorded_states(recording):
    c, msgs = recording
    tf = msgs[TF_TOPIC]
    assert {name for name, _, _ in tf} == {"foxglove.FrameTransforms"}
    per_robot = 8 * 20  # 20 Hz per robot over 8 s
    assert 0.9 * per_robot * 5 <= len(tf) <= 1.1 * per_robot * 5
    states = {(m["robot"], lt): m for k, v in msgs.items() if k.endswith("/state")
              for _, lt, m in v}
    checked = 0
    for _, log_time, msg in tf:
        (tr,) = msg["transforms"]
        s = states[(tr["child_frame_id"], log_time)]
        assert tr["translation"]["x"] == pytest.approx(s["x"], abs=1e-12)
        assert tr["translation"]["y"] == pytest.approx(s["y"], abs=1e-12)
        yaw = 2 * math.atan2(tr["rotation"]["z"], tr["rotation"]["w"])
        assert math.remainder(yaw - s["theta"], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        checked += 1
    assert checked == len(tf)


def test_scene_has_robots_paths_and_slots_that_converge(recording):
    c, msgs = recording
    _, _, last = msgs[SCENE_TOPIC][-1]
    ids = {e["id"] for e in last["entities"]}
    for r in c.robots:
        assert f"robot/{r.id}" in ids and f"path/{r.id}" in ids
    for r in c.followers():
        assert f"slot/{r.id}" in ids
        slot = next(e for e in last["entities"] if e["id"] == f"slot/{r.id}")
        line = slot["lines"][0]["points"]
        gap = math.hypot(line[0]["x"] - line[1]["x"], line[0]["y"] - line[1]["y"])
        assert gap < 0.05, (r.id, gap)  # converged formation: robot sits on its slot


def test_a_trail_reaches_its_robot_with_points_a_step_apart_and_no_more_than_asked(recording):
    c, msgs = recording
    _, log_time, last = msgs[SCENE_TOPIC][-1]
    here = {m["robot"]: m for k, v in msgs.items() if k.endswith("/state")
            for _, lt, m in v if lt <= log_time}  # each robot's newest state by then
    length = 6.0
    for r in c.robots:
        path = next(e for e in last["entities"] if e["id"] == f"path/{r.id}")
        pts = [(p["x"], p["y"]) for p in path["lines"][0]["points"]]
        steps = [math.dist(a, b) for a, b in itertools.pairwise(pts)]
        assert min(steps) >= TRAIL_STEP and len(pts) <= round(length / TRAIL_STEP), r.id
        assert len(pts) > 50, (r.id, len(pts))  # the robots drove about 5 m in 8 s
        # A new point comes once the robot is a step from the last one.
        assert math.dist(pts[-1], (here[r.id]["x"], here[r.id]["y"])) < TRAIL_STEP, r.id


def test_trail_length_is_in_metres():
    tap = FoxgloveTap(None, lambda *a: None, trail=2.0)
    for k in range(4000):  # 4 m along x at 1 mm a state
        tap.on_state("r1", k * 0.01, 0.001 * k, 0.0, 0.0, k)
    xs = [json.loads(p)["x"] for p in tap.paths["r1"]]
    assert len(xs) == round(2.0 / TRAIL_STEP) and xs[-1] > 3.9
    assert xs[-1] - xs[0] == pytest.approx(2.0 - TRAIL_STEP, rel=0.02)


def test_desired_slot_is_the_formation_geometry():
    c = cfg.load_config(CHAIN5)
    lead = Pose(1.0, 2.0, 0.4)
    r2 = c.robot("r2")
    x, y = desired_slot(r2, {"r1": lead})
    l, phi = l_phi(lead, Pose(x, y, 0.0))
    assert l == pytest.approx(r2.follow.l) and phi == pytest.approx(r2.follow.phi)
    r3 = c.robot("r3")
    a, b = Pose(0.0, 0.0, 0.0), Pose(-0.75, -1.299, 0.0)
    sx, sy = desired_slot(r3, {"r1": a, "r2": b, "r3": Pose(-1.4, 0.1, 0.0)})
    assert math.hypot(sx - a.x, sy - a.y) == pytest.approx(1.5)
    assert math.hypot(sx - b.x, sy - b.y) == pytest.approx(1.5, abs=1e-3)
    assert sx < -1.0  # the slot on the follower's side, not the mirror one ahead
    assert desired_slot(r3, {"r1": a, "r2": Pose(10.0, 0.0, 0.0), "r3": a}) is None


def test_layout_names_the_recorded_topics():
    layout = json.loads((ROOT / "configs" / "foxglove" / "chain5-layout.json").read_text())
    text = json.dumps(layout)
    assert "3D!" in text and SCENE_TOPIC in text
    assert "swarm/chain5/r2/telemetry" in text
