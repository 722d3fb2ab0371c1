"""Relative geometry (swarm.model.geometry): Eq. 2, Eq. 3 and their symmetries.

Oracles: central finite differences of Eq. 2 along motions integrated with the exact kinematics,
the inverse relation ``place_follower`` / ``l_phi``, and invariance under rigid motions.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm.model.angles import wrap
from swarm.model.geometry import (
    l_phi,
    l_phi_rates,
    place_follower,
    relative_step_inputs,
    theta12,
)
from swarm.model.unicycle import Pose, step

SETTINGS = settings(max_examples=150, deadline=None)

coords = st.floats(-20.0, 20.0, allow_nan=False)
angles = st.floats(-math.pi, math.pi, allow_nan=False)
wide_angles = st.floats(-20.0, 20.0, allow_nan=False)
distances = st.floats(0.3, 10.0, allow_nan=False)
speeds = st.floats(-2.0, 2.0, allow_nan=False)
rates = st.floats(-3.0, 3.0, allow_nan=False)
offsets = st.floats(0.0, 0.5, allow_nan=False)
poses = st.builds(Pose, coords, coords, wide_angles)


def rotate_translate(p: Pose, alpha: float, tx: float, ty: float) -> Pose:
    """The pose seen after rotating the world by alpha about the origin and shifting it."""
    c, s = math.cos(alpha), math.sin(alpha)
    return Pose(c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty, p[2] + alpha)


# --------------------------------------------------------------------------- Eq. 2 known answers


def test_follower_straight_behind_has_phi_pi():
    leader = Pose(1.0, 0.0, 0.0)
    follower = Pose(-1.0, 0.0, 0.3)
    l, phi = l_phi(leader, follower)
    assert l == pytest.approx(2.0)
    assert phi == pytest.approx(math.pi)
    assert theta12(leader, follower) == pytest.approx(-0.3)


def test_follower_on_leaders_left_has_phi_half_pi():
    # Leader heading +y at the origin; follower at (-1, 0) is on the leader's left.
    l, phi = l_phi(Pose(0.0, 0.0, math.pi / 2), Pose(-1.0, 0.0, 0.0))
    assert (l, phi) == pytest.approx((1.0, math.pi / 2))


def test_paper_exp2_initial_geometry():
    # docs/design.md section 3 (ERRATUM: y2(0) = +0.85): (l, phi)(0) = (1.04, 1.4) as printed.
    l, phi = l_phi(Pose(0.0, 0.0, math.pi / 4), Pose(-0.6, 0.85, math.pi / 3))
    assert l == pytest.approx(1.04, abs=0.005)
    assert phi == pytest.approx(1.4, abs=0.02)


# --------------------------------------------------------------------------- Eq. 3 vs FD of Eq. 2


@SETTINGS
@given(
    st.builds(Pose, coords, coords, wide_angles), distances, angles, angles,
    speeds, rates, speeds, rates, offsets,
)
def test_eq3_matches_finite_differences_of_eq2(leader, l, phi, th2, v1, w1, v2, w2, d):
    follower = place_follower(leader, l, phi, th2)
    h = 1e-5
    lp, pp = l_phi(step(leader, v1, w1, h, d), step(follower, v2, w2, h, d))
    lm, pm = l_phi(step(leader, v1, w1, -h, d), step(follower, v2, w2, -h, d))
    l_fd = (lp - lm) / (2 * h)
    phi_fd = wrap(pp - pm) / (2 * h)
    l0, phi0 = l_phi(leader, follower)
    ldot, phidot = l_phi_rates(l0, phi0, theta12(leader, follower), v1, w1, v2, w2, d)
    scale = 1.0 + abs(v1) + abs(v2) + abs(w1) * (l + d) + abs(w2) * d
    assert ldot == pytest.approx(l_fd, abs=2e-6 * scale)
    assert phidot == pytest.approx(phi_fd, abs=2e-6 * scale / l)


@SETTINGS
@given(distances, angles, angles, speeds, rates, speeds, rates, offsets)
def test_eq3_matches_finite_differences_in_leader_frame(l, phi, th12, v1, w1, v2, w2, d):
    # The same check through relative_step_inputs, which realises (l, phi, theta12) directly.
    leader, follower = relative_step_inputs(l, phi, th12)
    l_back, phi_back = l_phi(leader, follower)
    assert l_back == pytest.approx(l, abs=1e-12)
    assert abs(wrap(phi_back - phi)) <= 1e-12
    assert abs(wrap(theta12(leader, follower) - th12)) <= 1e-12
    h = 1e-5
    lp, pp = l_phi(step(leader, v1, w1, h, d), step(follower, v2, w2, h, d))
    lm, pm = l_phi(step(leader, v1, w1, -h, d), step(follower, v2, w2, -h, d))
    ldot, phidot = l_phi_rates(l, phi, th12, v1, w1, v2, w2, d)
    scale = 1.0 + abs(v1) + abs(v2) + abs(w1) * (l + d) + abs(w2) * d
    assert ldot == pytest.approx((lp - lm) / (2 * h), abs=2e-6 * scale)
    assert phidot == pytest.approx(wrap(pp - pm) / (2 * h), abs=2e-6 * scale / l)


def test_eq3_known_answer_pure_translation():
    # Both robots drive straight at the same speed and heading: nothing changes.
    ldot, phidot = l_phi_rates(1.5, 2.0, 0.0, 0.8, 0.0, 0.8, 0.0, 0.1)
    assert (ldot, phidot) == pytest.approx((0.0, 0.0), abs=1e-15)
    # Follower straight behind (phi = pi) and slower by 0.3 m/s: l grows at 0.3 m/s.
    ldot, phidot = l_phi_rates(1.5, math.pi, 0.0, 1.0, 0.0, 0.7, 0.0, 0.1)
    assert (ldot, phidot) == pytest.approx((0.3, 0.0), abs=1e-15)


def test_eq3_known_answer_leader_turning_in_place():
    # Leader spins in place (v1 = 0, d = 0), follower still: the bearing, measured from the
    # leader's heading, turns at -omega1.
    ldot, phidot = l_phi_rates(2.0, 0.7, 0.4, 0.0, 0.5, 0.0, 0.0, 0.0)
    assert (ldot, phidot) == pytest.approx((0.0, -0.5), abs=1e-15)


# --------------------------------------------------------------------------- place_follower


@SETTINGS
@given(poses, distances, wide_angles, wide_angles)
def test_place_follower_inverts_l_phi(leader, l, phi, th):
    follower = place_follower(leader, l, phi, th)
    l2, phi2 = l_phi(leader, follower)
    assert l2 == pytest.approx(l, rel=1e-12, abs=1e-12)
    assert abs(wrap(phi2 - phi)) <= 1e-9
    assert -math.pi < phi2 <= math.pi
    assert abs(wrap(follower.theta - th)) <= 1e-12
    assert -math.pi < follower.theta <= math.pi


@SETTINGS
@given(poses, poses)
def test_l_phi_then_place_follower_recovers_the_pose(leader, follower):
    l, phi = l_phi(leader, follower)
    assume(l > 1e-3)
    back = place_follower(leader, l, phi, follower.theta)
    assert back.x == pytest.approx(follower.x, abs=1e-9)
    assert back.y == pytest.approx(follower.y, abs=1e-9)
    assert abs(wrap(back.theta - follower.theta)) <= 1e-12


# ------------------------------------------------------------------------- rigid-motion invariance


@SETTINGS
@given(poses, poses, wide_angles, coords, coords)
def test_l_phi_theta12_invariant_under_rigid_motion(leader, follower, alpha, tx, ty):
    l, phi = l_phi(leader, follower)
    assume(l > 1e-3)
    th = theta12(leader, follower)
    a, b = rotate_translate(leader, alpha, tx, ty), rotate_translate(follower, alpha, tx, ty)
    l2, phi2 = l_phi(a, b)
    assert l2 == pytest.approx(l, rel=1e-9, abs=1e-9)
    assert abs(wrap(phi2 - phi)) <= 1e-7
    assert abs(wrap(theta12(a, b) - th)) <= 1e-12


@SETTINGS
@given(poses, poses, st.sampled_from([-2, -1, 1, 3]))
def test_l_phi_invariant_under_whole_turns_of_headings(leader, follower, k):
    # Headings are only defined mod 2 pi.
    shifted_l = Pose(leader.x, leader.y, leader.theta + 2 * math.pi * k)
    shifted_f = Pose(follower.x, follower.y, follower.theta - 2 * math.pi * k)
    l, phi = l_phi(leader, follower)
    l2, phi2 = l_phi(shifted_l, shifted_f)
    assert l2 == l
    assert abs(wrap(phi2 - phi)) <= 1e-12
    assert abs(wrap(theta12(shifted_l, shifted_f) - theta12(leader, follower))) <= 1e-12
