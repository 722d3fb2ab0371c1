"""Kinematics (swarm.model.unicycle, swarm.model.angles) against analytic oracles.

Oracles: a fine fourth-order Runge-Kutta integration of Eq. 1 (``velocity``), the group
property of a flow with constant inputs, and the definition of angle wrapping.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.model.angles import TWO_PI, wrap
from swarm.model.unicycle import Pose, step, velocity

SETTINGS = settings(max_examples=100, deadline=None)

coords = st.floats(-50.0, 50.0, allow_nan=False)
headings = st.floats(-10.0, 10.0, allow_nan=False)
speeds = st.floats(-3.0, 3.0, allow_nan=False)
# Angular rates: ordinary ones, exactly zero, tiny ones, and ones that put omega*dt/2 on either
# side of the 1e-6 switch of the closed form's sinc.
omegas = st.one_of(
    st.floats(-6.0, 6.0, allow_nan=False),
    st.just(0.0),
    st.floats(-1e-5, 1e-5, allow_nan=False),
    st.sampled_from([1e-12, -1e-9, 1.9e-6, 2.1e-6, -2e-6, 4e-6]),
)
offsets = st.floats(0.0, 0.5, allow_nan=False)
periods = st.floats(0.01, 1.0, allow_nan=False)
poses = st.builds(Pose, coords, coords, headings)


def rk4(pose, v, w, dt, d, n):
    """Integrate Eq. 1 with n classical RK4 steps (theta left unwrapped)."""
    x, y, th = (float(c) for c in pose)
    h = dt / n
    for _ in range(n):
        k1 = velocity((x, y, th), v, w, d)
        k2 = velocity((x + 0.5 * h * k1[0], y + 0.5 * h * k1[1], th + 0.5 * h * k1[2]), v, w, d)
        k3 = velocity((x + 0.5 * h * k2[0], y + 0.5 * h * k2[1], th + 0.5 * h * k2[2]), v, w, d)
        k4 = velocity((x + h * k3[0], y + h * k3[1], th + h * k3[2]), v, w, d)
        x += (h / 6.0) * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        y += (h / 6.0) * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        th += (h / 6.0) * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    return x, y, th


def assert_pose_close(a, b, tol):
    assert abs(a[0] - b[0]) <= tol, (a, b)
    assert abs(a[1] - b[1]) <= tol, (a, b)
    assert abs(wrap(a[2] - b[2])) <= tol, (a, b)


# --------------------------------------------------------------------------- step vs RK4


@SETTINGS
@given(poses, speeds, omegas, periods, offsets)
def test_step_matches_fine_rk4(pose, v, w, dt, d):
    exact = step(pose, v, w, dt, d)
    ref = rk4(pose, v, w, dt, d, n=1000)
    assert_pose_close(exact, ref, 1e-9)


@pytest.mark.parametrize("w", [0.0, 1e-13, -1e-8, 1.99e-6, 2.01e-6, 0.3, -4.0])
def test_step_matches_rk4_known_cases(w):
    pose = Pose(1.0, -2.0, 0.7)
    exact = step(pose, 1.3, w, 0.5, 0.1)
    ref = rk4(pose, 1.3, w, 0.5, 0.1, n=1000)
    assert_pose_close(exact, ref, 1e-10)


def test_step_straight_line_known_answer():
    # omega = 0: the point moves v dt along its heading, heading unchanged.
    p = step(Pose(1.0, 2.0, math.pi / 6), 2.0, 0.0, 0.5, 0.1)
    assert p.x == pytest.approx(1.0 + math.cos(math.pi / 6), abs=1e-15)
    assert p.y == pytest.approx(2.0 + math.sin(math.pi / 6), abs=1e-15)
    assert p.theta == pytest.approx(math.pi / 6, abs=1e-15)


def test_step_turn_in_place_known_answer():
    # v = 0: the axle centre stays put and the offset point swings on a circle of radius d.
    d = 0.25
    p = step(Pose(d, 0.0, 0.0), 0.0, math.pi / 2, 1.0, d)  # a quarter turn
    assert (p.x, p.y, p.theta) == pytest.approx((0.0, d, math.pi / 2), abs=1e-14)


def test_step_full_circle_known_answer():
    # v, omega constant for one period 2 pi / omega: back where it started.
    p0 = Pose(0.3, -0.4, 1.0)
    w = 0.7
    p = step(p0, 1.5, w, TWO_PI / w, 0.1)
    assert_pose_close(p, p0, 1e-12)


def test_step_is_continuous_across_the_sinc_switch():
    # omega dt / 2 = 1e-6 is where the closed form switches to a series.
    pose = Pose(0.0, 0.0, 0.4)
    below = step(pose, 1.0, 2e-6 * (1 - 1e-9), 1.0, 0.1)
    above = step(pose, 1.0, 2e-6 * (1 + 1e-9), 1.0, 0.1)
    assert_pose_close(below, above, 1e-14)


def test_step_heading_is_wrapped():
    p = step(Pose(0.0, 0.0, 3.0), 0.0, 1.0, 1.0, 0.1)
    assert -math.pi < p.theta <= math.pi
    assert p.theta == pytest.approx(4.0 - TWO_PI, abs=1e-14)


# --------------------------------------------------------------------------- composition


@SETTINGS
@given(poses, speeds, omegas, periods, offsets)
def test_two_half_steps_equal_one_full_step(pose, v, w, dt, d):
    full = step(pose, v, w, dt, d)
    half = step(step(pose, v, w, dt / 2, d), v, w, dt / 2, d)
    assert_pose_close(full, half, 1e-11)


@SETTINGS
@given(poses, speeds, omegas, periods, periods, offsets)
def test_steps_compose_for_unequal_lengths(pose, v, w, t1, t2, d):
    assert_pose_close(step(pose, v, w, t1 + t2, d),
                      step(step(pose, v, w, t1, d), v, w, t2, d), 1e-11)


@SETTINGS
@given(poses, speeds, omegas, periods, offsets)
def test_negative_step_inverts(pose, v, w, dt, d):
    back = step(step(pose, v, w, dt, d), v, w, -dt, d)
    assert_pose_close(back, pose, 1e-11)


@SETTINGS
@given(poses, speeds, omegas, offsets)
def test_zero_step_is_identity(pose, v, w, d):
    assert_pose_close(step(pose, v, w, 0.0, d), pose, 1e-15)  # wrap rounds by 1 ulp


# --------------------------------------------------------------------------- velocity


def test_velocity_known_answer():
    # Heading +y, v = 2, omega = 3, d = 0.1: forward 2 along +y, and d omega = 0.3 along -x.
    vx, vy, vth = velocity(Pose(0.0, 0.0, math.pi / 2), 2.0, 3.0, 0.1)
    assert (vx, vy, vth) == pytest.approx((-0.3, 2.0, 3.0), abs=1e-15)


# --------------------------------------------------------------------------- wrap

angles = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(angles)
def test_wrap_range_and_congruence(a):
    w = wrap(a)
    assert -math.pi < w <= math.pi
    # a - w is a whole number of turns, up to the rounding of a itself.
    turns = (a - w) / TWO_PI
    tol = 8 * math.ulp(max(abs(a), math.pi)) / TWO_PI + 1e-15
    assert abs(turns - round(turns)) <= tol
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9 * (1 + abs(a) * 1e-6))
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9 * (1 + abs(a) * 1e-6))


@settings(max_examples=200, deadline=None)
@given(st.floats(-math.pi, math.pi, allow_nan=False, exclude_min=True))
def test_wrap_is_identity_inside_the_interval(a):
    assert wrap(a) == pytest.approx(a, abs=1e-15)  # (a + pi) - pi rounds


@settings(max_examples=100, deadline=None)
@given(angles)
def test_wrap_is_idempotent(a):
    assert wrap(wrap(a)) == pytest.approx(wrap(a), abs=1e-15)


@pytest.mark.parametrize(
    "a, expected",
    [(0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
     (-3 * math.pi, math.pi), (TWO_PI, 0.0), (1.5 * math.pi, -0.5 * math.pi),
     (-1.5 * math.pi, 0.5 * math.pi), (7.0, 7.0 - TWO_PI)],
)
def test_wrap_known_answers(a, expected):
    assert wrap(a) == pytest.approx(expected, abs=1e-14)
    assert -math.pi < wrap(a) <= math.pi


@settings(max_examples=50, deadline=None)
@given(st.lists(angles, min_size=1, max_size=20))
def test_wrap_of_an_array_matches_wrap_of_each_float(values):
    out = wrap(np.array(values), np)
    assert np.all(out > -math.pi) and np.all(out <= math.pi)
    for a, w in zip(values, out, strict=True):
        # Both are in (-pi, pi] and congruent to a; they may differ only by rounding,
        # or by one turn at the +-pi seam.
        diff = abs(w - wrap(a))
        assert min(diff, abs(diff - TWO_PI)) <= 8 * math.ulp(max(abs(a), math.pi))


def test_wrap_of_an_array_at_the_seam():
    out = wrap(np.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi]), np)
    assert np.allclose(out, math.pi)
