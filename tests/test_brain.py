"""One factory builds every follower's brain (swarm.agent.brain): the robot's role and the
batch simulator get theirs from it, so a brain built for one robot on floats and the same
robot as one column of arrays decide the same inputs from the same view, for every law and
observer kind a config can name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm import config as cfg
from swarm.agent.brain import brain, brain_kind
from swarm.agent.follower import LeaderView
from swarm.agent.role import FollowerRole
from swarm.model.unicycle import Pose
from swarm.model.xp import ARRAY, SCALAR
from swarm.sim import runs
from swarm.wire.status import Status

BASE = """
name = "kinds"
duration = 2.0
rate = 100.0
d = 0.1
seed = 4

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
omega = "0.1"

[[robots]]
id = "r2"
pose = [-0.8, 0.3, 0.2]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 2.5
[robots.controller]
{controller}
[robots.observer]
{observer}
[robots.sensor]
range_noise_var = 0.01
"""
CONTROLLERS = ['kind = "iol"\nk = [2.0, 1.5]', 'kind = "linearized"\na = 1.2',
               'kind = "lqr"\nq = [1.0, 2.0]\nr = [1.0, 1.0]']
OBSERVERS = ['kind = "none"', 'kind = "luenberger"\nh1 = 4.0',
             'kind = "ekf"\nq = [1e-5, 1e-5]\np0 = [0.2, 1.0]']


@pytest.mark.parametrize("observer", OBSERVERS, ids=["measured", "luenberger", "ekf"])
@pytest.mark.parametrize("controller", CONTROLLERS, ids=["iol", "linearized", "lqr"])
def test_one_robot_and_one_column_of_a_batch_decide_alike(controller, observer):
    config = cfg.parse_config(BASE.format(controller=controller, observer=observer), "kinds")
    robot = config.robot("r2")
    alone = FollowerRole(config, robot, None).brain  # what a robot process runs
    column = runs.brain(runs.of([config], "r2"))  # what the batch simulator runs
    assert type(alone) is type(column) and type(alone.law) is type(column.law)
    assert brain_kind(robot)[:2] == ("l-phi", type(robot.controller).__name__)
    own = Pose(-0.8, 0.3, 0.2)
    for k in range(50):  # the estimators' and the noise streams' states advance alike
        t = k * config.dt
        lead = LeaderView(Pose(0.5 * t, 0.0, 0.1 * t), 0.5, 0.1)
        a = alone.tick(own, lead)
        b = column.tick(Pose(*(np.array([x]) for x in own)),
                        LeaderView(Pose(*(np.array([x]) for x in lead.pose)), np.array([0.5]),
                                   np.array([0.1])), np.array([True]))
        assert math.isclose(a.v, float(b.v[0]), rel_tol=1e-9, abs_tol=1e-12), (k, a, b)
        assert math.isclose(a.w, float(b.w[0]), rel_tol=1e-9, abs_tol=1e-12), (k, a, b)
        own = Pose(own.x + 0.01 * a.v * math.cos(own.theta),
                   own.y + 0.01 * a.v * math.sin(own.theta), own.theta + 0.01 * a.w)


def test_a_leader_has_no_brain():
    config = cfg.parse_config(BASE.format(controller=CONTROLLERS[0], observer=OBSERVERS[0]),
                              "kinds")
    with pytest.raises(ValueError, match="'r1' is a leader"):
        brain([(config, "r1")])
    with pytest.raises(ValueError, match="'r1' is a leader"):
        brain([(config, "r1")], ARRAY)


@pytest.mark.parametrize("stale_after", [0.05, 5.0])
def test_the_decision_rule_is_the_one_both_engines_run(monkeypatch, stale_after):
    """A change of swarm.agent.rule changes the reference engine and the batch engine alike:
    made to call every sample older than a tick stale, both brake from the first tick on
    wherever the follower's leader data is older than that, and agree tick for tick."""
    from swarm.agent import rule
    from swarm.sim.batch import simulate_batch
    from swarm.sim.engine import simulate

    text = BASE.format(controller=CONTROLLERS[0], observer=OBSERVERS[0])
    text = text.replace("phi = 2.5\n", f"phi = 2.5\n[robots.link]\nlatency = 0.03\n"
                                       f"stale_after = {stale_after}\n")
    config = cfg.parse_config(text, "kinds")
    honest = [simulate(config).links[0].status, simulate_batch([config], trace=True)[0]
              .links[0].status]
    real = rule.trouble

    def strict(age, waiting, stale_after, held=rule.OK, xp=SCALAR):
        return real(age, waiting, stale_after * 0 + 0.005, held, xp)

    monkeypatch.setattr(rule, "trouble", strict)
    changed = [simulate(config).links[0].status, simulate_batch([config], trace=True)[0]
               .links[0].status]
    assert changed[0] == changed[1]  # the two engines, tick for tick
    assert honest[0] == honest[1]
    # 30 ms of latency: under the strict rule every tick with data is stale, in both.
    assert set(changed[0][10:]) == {Status.STALE}
    assert (Status.OK in honest[0]) is (stale_after > 0.03)
