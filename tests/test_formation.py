"""Formation quantities (swarm.model.formation): errors, slot and divergence of a relation.

Oracles: a follower placed in its slot has zero error; errors, slots and the divergence
verdict are invariant under rigid motions of the world frame; the l-l slot lies on both
distance circles; the divergence rule's bounds are those of docs/design.md section 5.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm.model.formation import (
    DIVERGENCE_FACTOR,
    Relation,
    difference,
    error_series,
    is_diverged,
    measure,
    slot,
    true_errors,
)
from swarm.model.geometry import l_phi, place_follower
from swarm.model.unicycle import Pose

SETTINGS = settings(max_examples=150, deadline=None)
coords = st.floats(-20.0, 20.0, allow_nan=False)
angles = st.floats(-math.pi, math.pi, allow_nan=False)
distances = st.floats(0.3, 10.0, allow_nan=False)
poses = st.builds(Pose, coords, coords, angles)


def moved(p: Pose, alpha: float, tx: float, ty: float) -> Pose:
    c, s = math.cos(alpha), math.sin(alpha)
    return Pose(c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty, p[2] + alpha)


@SETTINGS
@given(poses, distances, angles, angles)
def test_l_phi_follower_in_its_slot_has_zero_error(leader, l, phi, heading):
    rel = Relation("l-phi", ("a",), (l, phi))
    x, y = slot(rel, Pose(0.0, 0.0, 0.0), [leader])
    e = true_errors(rel, Pose(x, y, heading), [leader])
    assert e == pytest.approx((0.0, 0.0), abs=1e-9)


@SETTINGS
@given(poses, distances, distances, st.floats(0.02, 0.98), angles)
def test_l_l_slot_lies_on_both_circles_on_the_followers_side(a, ra, rb, frac, bearing):
    rel = Relation("l-l", ("a", "b"), (ra, rb))
    dist = abs(ra - rb) + frac * (ra + rb - abs(ra - rb))  # the circles meet at two points
    b = Pose(a[0] + dist * math.cos(bearing), a[1] + dist * math.sin(bearing), 0.0)
    own = Pose(a[0] + 0.3, a[1] - 0.7, 0.0)
    s = slot(rel, own, [a, b])
    assert s is not None
    assert true_errors(rel, Pose(*s, 0.0), [a, b]) == pytest.approx((0.0, 0.0), abs=1e-6)
    other = _other_intersection(a, b, s)  # of the two, the one nearer the follower
    assert math.dist(s, own[:2]) <= math.dist(other, own[:2]) + 1e-9


def _other_intersection(a, b, s):
    # Reflect s across the line through a and b.
    dx, dy = b[0] - a[0], b[1] - a[1]
    t = ((s[0] - a[0]) * dx + (s[1] - a[1]) * dy) / (dx * dx + dy * dy)
    fx, fy = a[0] + t * dx, a[1] + t * dy
    return 2 * fx - s[0], 2 * fy - s[1]


def test_l_l_slot_is_none_when_the_circles_do_not_meet():
    rel = Relation("l-l", ("a", "b"), (1.0, 1.0))
    own = Pose(0.0, 1.0, 0.0)
    assert slot(rel, own, [Pose(0.0, 0.0, 0.0), Pose(5.0, 0.0, 0.0)]) is None
    assert slot(rel, own, [Pose(0.0, 0.0, 0.0), Pose(0.0, 0.0, 1.0)]) is None


@SETTINGS
@given(poses, poses, poses, distances, angles, angles, coords, coords)
def test_errors_and_slots_do_not_depend_on_the_world_frame(a, b, own, l, phi, alpha, tx, ty):
    for rel, leaders in ((Relation("l-phi", ("a",), (l, phi)), [a]),
                         (Relation("l-l", ("a", "b"), (l, l + 0.5)), [a, b])):
        assume(all(math.dist(p[:2], own[:2]) > 1e-3 for p in leaders))
        # A follower on the line through its two leaders is as near one l-l slot as the other.
        assume(abs((b[0] - a[0]) * (own[1] - a[1]) - (b[1] - a[1]) * (own[0] - a[0])) > 1e-3)
        e = true_errors(rel, own, leaders)
        e2 = true_errors(rel, moved(own, alpha, tx, ty), [moved(p, alpha, tx, ty) for p in leaders])
        # The same errors; a bearing error of pi may come out as -pi after rounding.
        assert difference(rel, e2, e) == pytest.approx((0.0, 0.0), abs=1e-7)
        s, s2 = slot(rel, own, leaders), slot(rel, moved(own, alpha, tx, ty),
                                              [moved(p, alpha, tx, ty) for p in leaders])
        if s is not None and s2 is not None:
            assert s2 == pytest.approx(moved(Pose(*s, 0.0), alpha, tx, ty)[:2], abs=1e-6)


def test_measure_is_l_phi_or_the_two_distances():
    a, b, own = Pose(0.0, 0.0, 0.0), Pose(3.0, 0.0, 0.0), Pose(0.0, -4.0, 1.0)
    assert measure(Relation("l-phi", ("a",), (1.0, 0.0)), own, [a]) == l_phi(a, own)
    assert measure(Relation("l-l", ("a", "b"), (1.0, 1.0)), own, [a, b]) == \
        pytest.approx((4.0, 5.0))


def test_bearing_error_wraps():
    rel = Relation("l-phi", ("a",), (1.0, math.pi - 0.1))
    own = place_follower(Pose(0.0, 0.0, 0.0), 1.0, -math.pi + 0.1, 0.0)
    assert true_errors(rel, own, [Pose(0.0, 0.0, 0.0)]) == pytest.approx((0.0, 0.2), abs=1e-9)


def test_error_series_matches_the_pointwise_errors_and_keeps_gaps():
    rel = Relation("l-l", ("a", "b"), (1.0, 2.0))
    rng = np.random.default_rng(3)
    own, a, b = (rng.uniform(-5, 5, (20, 3)) for _ in range(3))
    a[4] = np.nan
    out = error_series(rel, own, [a, b])
    assert np.isnan(out[4]).all() and np.isfinite(np.delete(out, 4, axis=0)).all()
    for i in (0, 7, 19):
        assert tuple(out[i]) == true_errors(rel, Pose(*own[i]), [Pose(*a[i]), Pose(*b[i])])


@pytest.mark.parametrize("scheme, errors, diverged", [
    ("l-phi", (0.0, 3.0), False),  # any bearing error is bounded
    ("l-phi", (DIVERGENCE_FACTOR * 1.5 - 1e-9, 0.0), False),
    ("l-phi", (DIVERGENCE_FACTOR * 1.5 + 1e-9, 0.0), True),
    ("l-phi", (-DIVERGENCE_FACTOR * 1.5 - 1e-9, 0.0), True),
    ("l-phi", (0.0, math.nan), True),
    ("l-phi", (math.inf, 0.0), True),
    ("l-l", (0.0, DIVERGENCE_FACTOR * 2.0 + 1e-9), True),
    ("l-l", (0.0, DIVERGENCE_FACTOR * 2.0 - 1e-9), False),
])
def test_divergence_rule(scheme, errors, diverged):
    rel = Relation(scheme, ("a",) if scheme == "l-phi" else ("a", "b"), (1.5, 2.0))
    assert is_diverged(rel, errors) is diverged
    series = np.zeros((5, 2))
    series[3] = errors
    assert is_diverged(rel, series) is diverged
    assert is_diverged(rel, np.zeros((0, 2))) is False


def test_a_configs_follow_tables_are_relations():
    from swarm import config as cfg

    c = cfg.load_config(Path(__file__).resolve().parents[1] / "configs" / "chain5.toml")
    r2, r3 = c.robot("r2").relation, c.robot("r3").relation
    assert r2 == Relation("l-phi", ("r1",), (c.robot("r2").follow.l, c.robot("r2").follow.phi))
    assert r3.scheme == "l-l" and r3.leaders == tuple(c.leaders_of("r3"))
    assert c.robot("r1").relation is None
