"""Control laws (swarm.control) against analytic oracles and known answers.

Oracles: Eq. 3 itself (``l_phi_rates``) for the feed-forward and the inverses, numerical
Jacobians for the linearization (docs/design.md section 2, with its ERRATUM on ``B``), closed-form
eigen-structure for the paper's gain schedule, ``scipy.linalg.expm`` and scipy's Riccati
solvers for the LQR, a damped-least-squares formula for ``l-l``, and rigid-motion invariance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import Phase, assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm, solve_discrete_are

from swarm.agent.follower import LeaderView, Limits, LLFollower, LPhiFollower
from swarm.control.iol import IOL, invert_l_phi
from swarm.control.linearized import Linearized
from swarm.control.ll import LL, NEAR_SINGULAR, OK, LeaderLink
from swarm.control.lqr import LQR, clqr, doubling, hewer, zoh
from swarm.control.saturation import saturate
from swarm.model.angles import wrap
from swarm.model.geometry import l_phi, l_phi_rates, place_follower, theta12
from swarm.model.pair import Relative, Target, feedforward, linearization
from swarm.model.unicycle import Pose, step

SETTINGS = settings(max_examples=100, deadline=None)

angles = st.floats(-math.pi, math.pi, allow_nan=False)
speeds = st.floats(-2.0, 2.0, allow_nan=False)
rates = st.floats(-2.0, 2.0, allow_nan=False)
ranges = st.floats(0.3, 5.0, allow_nan=False)
offsets = st.floats(0.05, 0.5, allow_nan=False)
coords = st.floats(-20.0, 20.0, allow_nan=False)
targets = st.builds(Target, ranges, angles)


def dlqr(ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Discrete LQR gain from scipy's Riccati solver (the oracle of Hewer's iteration and
    of the doubling algorithm)."""
    p = solve_discrete_are(ad, bd, q, r)
    return np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)


def spectral_radius(m: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(m))))


# =========================================================================== feed-forward u_ss


@SETTINGS
@given(angles, speeds, rates, targets, offsets)
def test_feedforward_holds_the_desired_formation(th12, v1, w1, target, d):
    v_ss, w_ss = feedforward(Relative(target.l, target.phi, th12, v1, w1), target, d)
    ldot, phidot = l_phi_rates(target.l, target.phi, th12, v1, w1, v_ss, w_ss, d)
    scale = 1.0 + abs(v1) + abs(w1) * (target.l + d)
    assert ldot == pytest.approx(0.0, abs=1e-12 * scale)
    assert phidot == pytest.approx(0.0, abs=1e-12 * scale / target.l)


def test_feedforward_known_answer_straight_line():
    # Leader straight ahead at speed 1 with the same heading: the follower copies it.
    v_ss, w_ss = feedforward(Relative(1.0, math.pi, 0.0, 1.0, 0.0), Target(1.0, math.pi), 0.1)
    assert (v_ss, w_ss) == pytest.approx((1.0, 0.0), abs=1e-15)


def test_feedforward_does_not_depend_on_the_measured_l_phi():
    # u_ss is a function of (theta12, v1, w1, l_d, phi_d) only.
    t = Target(1.2, 0.8)
    a = feedforward(Relative(1.0, 0.1, 0.4, 0.9, 0.3), t, 0.1)
    b = feedforward(Relative(3.0, -2.0, 0.4, 0.9, 0.3), t, 0.1)
    assert a == b


# =========================================================================== linearization (A, B)


def error_dynamics(e, u0, th12, v1, w1, target, d):
    """e' = f(e, u0) of the nonlinear Eq. 3 with u = u_ss + u0, theta12 held."""
    v_ss, w_ss = feedforward(Relative(0.0, 0.0, th12, v1, w1), target, d)
    return np.array(l_phi_rates(target.l + e[0], target.phi + e[1], th12, v1, w1,
                                v_ss + u0[0], w_ss + u0[1], d))


def numerical_jacobians(th12, v1, w1, target, d, h=1e-6):
    z = np.zeros(2)
    ja, jb = np.zeros((2, 2)), np.zeros((2, 2))
    for i in range(2):
        dz = np.zeros(2)
        dz[i] = h
        ja[:, i] = (error_dynamics(dz, z, th12, v1, w1, target, d)
                    - error_dynamics(-dz, z, th12, v1, w1, target, d)) / (2 * h)
        jb[:, i] = (error_dynamics(z, dz, th12, v1, w1, target, d)
                    - error_dynamics(z, -dz, th12, v1, w1, target, d)) / (2 * h)
    return ja, jb


@SETTINGS
@given(angles, speeds, rates, targets, offsets)
def test_linearization_matches_numerical_jacobians(th12, v1, w1, target, d):
    rel = Relative(target.l, target.phi, th12, v1, w1)
    a, b = linearization(rel, target, d)
    ja, jb = numerical_jacobians(th12, v1, w1, target, d)
    scale = 1.0 + abs(v1) / target.l + abs(w1) * (1 + target.l + d / target.l)
    np.testing.assert_allclose(a, ja, atol=1e-6 * scale)
    np.testing.assert_allclose(b, jb, atol=1e-6 * (1 + 1 / target.l))


def test_linearization_erratum_b_carries_one_over_ld():
    # docs/design.md ERRATUM: B's second row is [-sin g0 / l_d, d cos g0 / l_d] (paper omits 1/l_d).
    target, d = Target(2.0, 0.3), 0.1
    rel = Relative(2.0, 0.3, 0.5, 1.0, 0.4)
    _, b = linearization(rel, target, d)
    g0 = 0.5 + 0.3
    assert b[1] == pytest.approx([-math.sin(g0) / 2.0, d * math.cos(g0) / 2.0], abs=1e-15)
    assert np.linalg.det(b) == pytest.approx(d / target.l, abs=1e-15)
    _, jb = numerical_jacobians(0.5, 1.0, 0.4, target, d)
    assert jb[1] == pytest.approx(b[1], abs=1e-8)
    assert jb[1] != pytest.approx([-math.sin(g0), d * math.cos(g0)], abs=1e-3)


# =========================================================================== paper's gain schedule


@SETTINGS
@given(st.floats(0.1, 30.0), angles, speeds, rates, targets, offsets)
def test_paper_schedule_is_hurwitz(a_gain, th12, v1, w1, target, d):
    g0 = th12 + target.phi
    assume(abs(math.cos(g0)) > 1e-3)
    rel = Relative(target.l, target.phi, th12, v1, w1)
    law = Linearized(a_gain, d)
    k1, k4 = law.gains(rel, target)
    assert k1 == pytest.approx(a_gain * math.cos(g0))
    assert k4 == pytest.approx(k1 * target.l / d)
    a, b = linearization(rel, target, d)
    acl = a - b @ np.diag([k1, k4])
    assert np.trace(acl) == pytest.approx(-2 * a_gain * math.cos(g0) ** 2, rel=1e-9, abs=1e-12)
    expected_det = k1**2 * math.cos(g0) ** 2 + (w1 - k1 * math.sin(g0)) ** 2
    assert np.linalg.det(acl) == pytest.approx(expected_det, rel=1e-9, abs=1e-12)
    assert np.all(np.linalg.eigvals(acl).real < 0)


def test_paper_schedule_is_marginal_when_cos_g0_is_zero():
    # cos(g0) = 0 makes k1 = k4 = 0: the poles are those of A, on the imaginary axis.
    target, d = Target(1.0, math.pi / 2), 0.1
    rel = Relative(1.0, math.pi / 2, 0.0, 1.0, 0.5)
    k1, k4 = Linearized(12.0, d).gains(rel, target)
    a, b = linearization(rel, target, d)
    eig = np.linalg.eigvals(a - b @ np.diag([k1, k4]))
    assert np.max(np.abs(eig.real)) < 1e-12
    assert np.sort(np.abs(eig.imag)) == pytest.approx([0.5, 0.5])


@SETTINGS
@given(st.floats(0.1, 30.0), angles, speeds, rates, targets, offsets)
def test_linearized_law_holds_the_formation_and_has_the_designed_closed_loop(a_gain, th12, v1,
                                                                            w1, target, d):
    # Oracles from Eq. 3 alone (l_phi_rates), not from the law's own parts: at the target
    # the law's input keeps (l, phi) still; and the closed loop's Jacobian at the target
    # (central differences of Eq. 3 with the law plugged in) has the trace -2 a cos^2(g0)
    # and the positive determinant that docs/design.md derives.
    law = Linearized(a_gain, d)
    g0 = th12 + target.phi
    assume(abs(math.cos(g0)) > 0.2)

    def closed_loop(l, phi):
        v2, w2 = law(Relative(l, phi, th12, v1, w1), target)
        return np.array(l_phi_rates(l, phi, th12, v1, w1, v2, w2, d))

    assert closed_loop(target.l, target.phi) == pytest.approx((0.0, 0.0), abs=1e-9)
    h = 1e-6
    jac = np.column_stack([
        (closed_loop(target.l + h, target.phi) - closed_loop(target.l - h, target.phi)) / (2 * h),
        (closed_loop(target.l, target.phi + h) - closed_loop(target.l, target.phi - h)) / (2 * h),
    ])
    assert np.trace(jac) == pytest.approx(-2 * a_gain * math.cos(g0) ** 2, rel=1e-4, abs=1e-5)
    assert np.linalg.det(jac) > 0


# =========================================================================== IOL


@SETTINGS
@given(ranges, angles, angles, speeds, rates, st.floats(-3, 3), st.floats(-3, 3), offsets)
def test_invert_l_phi_reproduces_the_target_rates(l, phi, th12, v1, w1, ldot, phidot, d):
    v2, w2 = invert_l_phi(Relative(l, phi, th12, v1, w1), ldot, phidot, d)
    got = l_phi_rates(l, phi, th12, v1, w1, v2, w2, d)
    assert got[0] == pytest.approx(ldot, abs=1e-9)
    assert got[1] == pytest.approx(phidot, abs=1e-9)


@SETTINGS
@given(ranges, angles, speeds, rates, st.floats(0.1, 5), st.floats(0.1, 5), targets, offsets)
def test_iol_gives_the_designed_error_rates(l, phi, v1, w1, k1, k2, target, d):
    # gamma is free: cos(gamma) = 0 is not a singularity of the law (docs/design.md section 2).
    th12 = wrap(math.pi / 2 - phi)
    rel = Relative(l, phi, th12, v1, w1)
    v2, w2 = IOL(k1, k2, d)(rel, target)
    ldot, phidot = l_phi_rates(l, phi, th12, v1, w1, v2, w2, d)
    assert ldot == pytest.approx(-k1 * (l - target.l), abs=1e-9)
    assert phidot == pytest.approx(-k2 * wrap(phi - target.phi), abs=1e-9)


@settings(max_examples=15, deadline=None, phases=(Phase.explicit, Phase.reuse, Phase.generate))
@given(
    st.floats(0.5, 1.5), st.floats(0.5, 1.5),                 # k1, k2
    st.floats(0.8, 2.0), angles,                              # l_d, phi_d
    st.floats(0.05, 0.2), st.floats(0.05, 0.2),               # |e1(0)|, |e2(0)|
    st.booleans(), st.booleans(),                             # signs
    st.floats(0.3, 1.0), st.floats(0.0, 0.3), st.floats(0.2, 1.0),  # v1 = a0 + a1 cos(om t)
    st.floats(-0.4, 0.4), st.floats(0.0, 0.3),                # w1 = b0 + b1 sin(om t)
    angles, st.floats(-0.5, 0.5),                             # theta1(0), theta12(0)
)
def test_iol_closed_loop_decays_at_the_designed_rates(
    k1, k2, ld, phid, m1, m2, s1, s2, a0, a1, om, b0, b1, th1, th12_0
):
    d, dt, T = 0.1, 1e-3, 2.5
    target = Target(ld, phid)
    e10, e20 = (m1 if s1 else -m1), (m2 if s2 else -m2)
    leader = Pose(0.0, 0.0, th1)
    follower = place_follower(leader, ld + e10, phid + e20, th1 - th12_0)
    law = IOL(k1, k2, d)
    checks = {500, 1000, 1500, 2000, 2500}
    for n in range(int(round(T / dt)) + 1):
        t = n * dt
        l, phi = l_phi(leader, follower)
        e1, e2 = l - ld, wrap(phi - phid)
        if n in checks:
            assert e1 / (e10 * math.exp(-k1 * t)) == pytest.approx(1.0, abs=0.05), (t, e1)
            assert e2 / (e20 * math.exp(-k2 * t)) == pytest.approx(1.0, abs=0.05), (t, e2)
        v1 = a0 + a1 * math.cos(om * t)
        w1 = b0 + b1 * math.sin(om * t)
        v2, w2 = law(Relative(l, phi, theta12(leader, follower), v1, w1), target)
        leader = step(leader, v1, w1, dt, d)
        follower = step(follower, v2, w2, dt, d)


# =========================================================================== LQR


@SETTINGS
@given(
    st.one_of(rates, st.just(0.0), st.floats(-1e-9, 1e-9)),
    ranges, st.floats(0.001, 0.5), angles, offsets,
)
def test_zoh_equals_expm_of_the_augmented_matrix(w1, ld, dt, g0, d):
    a = np.array([[0.0, ld * w1], [-w1 / ld, 0.0]])
    b = np.array([[math.cos(g0), d * math.sin(g0)], [-math.sin(g0) / ld, d * math.cos(g0) / ld]])
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2:] = a, b
    m = expm(aug * dt)
    ad, bd = zoh(w1, ld, b, dt)
    np.testing.assert_allclose(ad, m[:2, :2], atol=1e-12)
    np.testing.assert_allclose(bd, m[:2, 2:], atol=1e-12)


@pytest.mark.parametrize("w1, dt", [(1.1e-6, 1e-3), (1e-6, 0.5), (3e-6, 0.01), (2e-10, 1.0),
                                    (0.0, 0.01), (0.7, 0.01)])
def test_zoh_small_coupling_entries_keep_relative_precision(w1, dt):
    # (1 - cos(w1 dt)) / w1 cancels for 1e-9 < w1 dt < 1e-6 (entry 0 instead of 5.5e-13 at
    # w1 = 1.1e-6, dt = 1e-3); 2 sin(w1 dt / 2)^2 / w1 does not.
    ld, b = 1.0, np.eye(2)
    _, bd = zoh(w1, ld, b, dt)
    # Integral of sin(w1 t) over [0, dt] (0.5 w1 dt^2 in the limit).
    exact = 2.0 * math.sin(0.5 * w1 * dt) ** 2 / w1 if w1 else 0.0
    assert bd[0, 1] == pytest.approx(ld * exact, rel=1e-6, abs=0.0)
    assert bd[1, 0] == pytest.approx(-exact / ld, rel=1e-6, abs=0.0)


def _hewer(ad, bd, q, r, k):
    """Hewer's iteration on matrices: the refined gain, or None where it gives up."""
    diag = [np.diag(np.asarray(m, dtype=float)) if np.ndim(m) == 2 else tuple(m) for m in (q, r)]
    gain, ok = hewer(tuple(ad.ravel()), tuple(bd.ravel()), tuple(diag[0]), tuple(diag[1]),
                     tuple(np.asarray(k, dtype=float).ravel()))
    return np.array(gain, dtype=float).reshape(2, 2) if ok else None


def _operating_point(th12, v1, w1, target, d, dt):
    rel = Relative(target.l, target.phi, th12, v1, w1)
    _, b = linearization(rel, target, d)
    return rel, zoh(w1, target.l, b, dt)


@SETTINGS
@given(angles, speeds, rates, targets, offsets, st.sampled_from([0.001, 0.01, 0.05]),
       st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))
def test_lqr_hewer_refinement_equals_dlqr_from_scratch(th12, v1, w1, target, d, dt, dth, dw):
    q, r = (400.0, 400.0), (1.0, 0.01)
    qm, rm = np.diag(q), np.diag(r)
    ctl = LQR(q, r, d, dt)
    rel0, (ad0, bd0) = _operating_point(th12, v1, w1, target, d, dt)
    k0 = ctl.gain(rel0, target)                      # first call: scipy
    np.testing.assert_allclose(k0, dlqr(ad0, bd0, qm, rm), rtol=1e-9, atol=1e-9)
    rel1, (ad1, bd1) = _operating_point(th12 + dth, v1, w1 + dw, target, d, dt)
    k_ref = dlqr(ad1, bd1, qm, rm)
    k_hewer = _hewer(ad1, bd1, qm, rm, k0)             # the refinement path itself
    assert k_hewer is not None
    scale = 1.0 + np.max(np.abs(k_ref))
    np.testing.assert_allclose(k_hewer, k_ref, atol=1e-7 * scale)
    k1 = ctl.gain(rel1, target)                      # second call: warm-started
    np.testing.assert_allclose(k1, k_ref, atol=1e-7 * scale)


@SETTINGS
@given(angles, speeds, rates, targets, offsets, st.sampled_from([0.0005, 0.001, 0.01, 0.1]),
       st.sampled_from([(400.0, 400.0), (1.0, 1.0), (1e4, 10.0)]),
       st.sampled_from([(1.0, 0.01), (0.01, 1e-4), (100.0, 1.0)]))
def test_doubling_gain_equals_scipys_riccati_solution(th12, v1, w1, target, d, dt, q, r):
    # scipy's solve_discrete_are (QZ) is the oracle; the doubling needs no starting gain.
    _, (ad, bd) = _operating_point(th12, v1, w1, target, d, dt)
    k, ok = doubling(tuple(ad.ravel()), tuple(bd.ravel()), q, r)
    assert ok
    k_ref = dlqr(ad, bd, np.diag(q), np.diag(r))
    np.testing.assert_allclose(np.reshape(k, (2, 2)), k_ref, rtol=1e-8,
                               atol=1e-9 * (1.0 + np.max(np.abs(k_ref))))


def test_doubling_over_runs_equals_each_run_alone():
    # Each run stops at its own convergence: its gain does not depend on its batch.
    rng = np.random.default_rng(7)
    target, d, dt = Target(1.0, 0.5), 0.1, 0.01
    points = [_operating_point(*rng.uniform(-3, 3, 1), *rng.uniform(0.1, 2, 1),
                               *rng.uniform(-2, 2, 1), target, d, dt)[1] for _ in range(25)]
    ad = tuple(np.array([p[0].ravel()[i] for p in points]) for i in range(4))
    bd = tuple(np.array([p[1].ravel()[i] for p in points]) for i in range(4))
    q, r = (400.0, 400.0), (1.0, 0.01)
    k, ok = doubling(ad, bd, q, r, xp=np)
    assert ok.all()
    for i, (a, b) in enumerate(points):
        ki, oki = doubling(tuple(a.ravel()), tuple(b.ravel()), q, r)
        assert oki and tuple(e[i] for e in k) == ki  # bit for bit


def test_doubling_refuses_what_has_no_solution():
    target, d, dt = Target(1.0, 0.5), 0.1, 0.01
    _, (ad, bd) = _operating_point(0.2, 1.0, 0.3, target, d, dt)
    k, ok = doubling(tuple(map(float, ad.ravel())), (math.nan,) * 4, (1.0, 1.0), (1.0, 1.0))
    assert not ok
    # A diverged run's non-finite operating point: no gain, and no exception.
    k, ok = doubling((math.inf,) * 4, tuple(map(float, bd.ravel())), (1.0, 1.0), (1.0, 1.0))
    assert not ok


def test_hewer_gives_up_on_a_destabilising_start():
    target, d, dt = Target(1.0, 0.5), 0.1, 0.01
    _, (ad, bd) = _operating_point(0.2, 1.0, 0.3, target, d, dt)
    assert _hewer(ad, bd, np.eye(2), np.eye(2), np.zeros((2, 2)) - 1e3 * np.eye(2)) is None


@SETTINGS
@given(angles, speeds, rates, targets, offsets, st.sampled_from([0.001, 0.01, 0.1]))
def test_scheduled_discrete_lqr_closed_loop_is_stable(th12, v1, w1, target, d, dt):
    ctl = LQR((400.0, 400.0), (1.0, 0.01), d, dt)
    rel, (ad, bd) = _operating_point(th12, v1, w1, target, d, dt)
    k = ctl.gain(rel, target)
    assert spectral_radius(ad - bd @ k) < 1.0
    # The DARE optimum is a stationary point of Hewer's iteration.
    np.testing.assert_allclose(_hewer(ad, bd, ctl.q, ctl.r, k), k, atol=1e-6 * (1 + abs(k).max()))


@SETTINGS
@given(angles, speeds, rates, targets, offsets)
def test_continuous_lqr_closed_loop_is_hurwitz(th12, v1, w1, target, d):
    ctl = LQR((400.0, 400.0), (1.0, 0.01), d, None)
    rel = Relative(target.l, target.phi, th12, v1, w1)
    a, b = linearization(rel, target, d)
    k = ctl.gain(rel, target)
    np.testing.assert_allclose(k, clqr(a, b, np.diag(ctl.q), np.diag(ctl.r)), rtol=1e-9)
    assert np.all(np.linalg.eigvals(a - b @ k).real < 0)


def test_lqr_law_is_feedforward_at_the_target():
    target, d = Target(1.0, math.pi / 4), 0.1
    rel = Relative(1.0, math.pi / 4, 0.3, 1.2, 0.2)
    assert LQR((1.0, 1.0), (1.0, 1.0), d, 0.01)(rel, target) == pytest.approx(
        feedforward(rel, target, d), abs=1e-12)


# =========================================================================== l-l


def ll_links(leader_a: Pose, leader_b: Pose, follower: Pose, va, wa, vb, wb):
    out = []
    for p, v, w in ((leader_a, va, wa), (leader_b, vb, wb)):
        l, phi = l_phi(p, follower)
        out.append(LeaderLink(l, phi, theta12(p, follower) + phi, v, w))
    return out


def ll_residuals(a: LeaderLink, b: LeaderLink, la_d, lb_d, k1, k2, d):
    ra = -k1 * (a.l - la_d) + a.v * math.cos(a.phi) + a.w * d * math.sin(a.phi)
    rb = -k2 * (b.l - lb_d) + b.v * math.cos(b.phi) + b.w * d * math.sin(b.phi)
    return np.array([ra, rb])


poses = st.builds(Pose, coords, coords, angles)


@SETTINGS
@given(poses, poses, poses, speeds, rates, speeds, rates, ranges, ranges,
       st.floats(0.2, 3), st.floats(0.2, 3), offsets)
def test_ll_exact_inverse_reproduces_the_target_rates(pa, pb, pf, va, wa, vb, wb, la_d, lb_d,
                                                      k1, k2, d):
    a, b = ll_links(pa, pb, pf, va, wa, vb, wb)
    assume(a.l > 0.3 and b.l > 0.3)
    assume(abs(math.sin(b.gamma - a.gamma)) >= 0.25)
    v3, w3, status = LL(k1, k2, d)(a, b, la_d, lb_d)
    assert status == OK
    # Each distance obeys the l' equation of its own pair (Eq. 3 with that leader's phi, theta).
    la_dot, _ = l_phi_rates(a.l, a.phi, theta12(pa, pf), va, wa, v3, w3, d)
    lb_dot, _ = l_phi_rates(b.l, b.phi, theta12(pb, pf), vb, wb, v3, w3, d)
    scale = 1.0 + abs(v3) + abs(w3) * d
    assert la_dot == pytest.approx(-k1 * (a.l - la_d), abs=1e-9 * scale)
    assert lb_dot == pytest.approx(-k2 * (b.l - lb_d), abs=1e-9 * scale)


def test_ll_exact_inverse_against_true_distance_rates():
    # Finite differences of the true distances under the commanded inputs (1 ms ZOH steps).
    d, k1, k2, h = 0.1, 1.0, 2.0, 1e-6
    pa, pb, pf = Pose(2.0, 1.0, 0.3), Pose(1.5, -1.5, -0.2), Pose(0.0, 0.0, 0.1)
    a, b = ll_links(pa, pb, pf, 1.0, 0.2, 0.8, -0.1)
    v3, w3, status = LL(k1, k2, d)(a, b, 2.0, 2.0)
    assert status == OK
    na = step(pa, 1.0, 0.2, h, d), step(pb, 0.8, -0.1, h, d), step(pf, v3, w3, h, d)
    pa_m, pb_m = step(pa, 1.0, 0.2, -h, d), step(pb, 0.8, -0.1, -h, d)
    pf_m = step(pf, v3, w3, -h, d)
    la_dot = (l_phi(na[0], na[2])[0] - l_phi(pa_m, pf_m)[0]) / (2 * h)
    lb_dot = (l_phi(na[1], na[2])[0] - l_phi(pb_m, pf_m)[0]) / (2 * h)
    assert la_dot == pytest.approx(-k1 * (a.l - 2.0), abs=1e-6)
    assert lb_dot == pytest.approx(-k2 * (b.l - 2.0), abs=1e-6)


@SETTINGS
@given(
    angles, st.one_of(st.just(0.0), st.floats(0.0, 0.199)), st.booleans(), st.booleans(),
    ranges, ranges, angles, angles, speeds, rates, speeds, rates, offsets,
)
def test_ll_near_collinear_is_finite_bounded_and_flagged(
    g13, s, flip, opposite, la, lb, phia, phib, va, wa, vb, wb, d
):
    sigma, lam, k1, k2 = 0.2, 0.2, 1.0, 1.5
    # g23 with sin(g23 - g13) = +-s exactly up to rounding; s = 0 gives exact collinearity.
    delta = math.asin(s) if not opposite else math.pi - math.asin(s)
    g23 = g13 + (-delta if flip else delta)
    a = LeaderLink(la, phia, g13, va, wa)
    b = LeaderLink(lb, phib, g23, vb, wb)
    v3, w3, status = LL(k1, k2, d, sigma=sigma, lam=lam)(a, b, 1.0, 1.0)
    m = np.array([[math.cos(g13), math.sin(g13)], [math.cos(g23), math.sin(g23)]])
    det = np.linalg.det(m)
    assume(abs(det) < sigma)
    assert status == NEAR_SINGULAR
    assert math.isfinite(v3) and math.isfinite(w3)
    r = ll_residuals(a, b, 1.0, 1.0, k1, k2, d)
    lam_now = lam * math.sqrt(1.0 - (det / sigma) ** 2)
    s_vec = np.array([v3, d * w3])
    assert np.linalg.norm(s_vec) <= np.linalg.norm(r) / (2 * lam_now) * (1 + 1e-9) + 1e-12
    # And it is the damped least-squares solution M^T (M M^T + lambda^2 I)^-1 r.
    dls = m.T @ np.linalg.solve(m @ m.T + lam_now**2 * np.eye(2), r)
    np.testing.assert_allclose(s_vec, dls, atol=1e-9 * (1 + np.linalg.norm(r)))


def test_ll_exactly_collinear_known_case():
    # Both leaders straight ahead of the follower (gamma13 = gamma23): det M = 0 exactly.
    a = LeaderLink(1.0, math.pi, math.pi, 1.0, 0.0)
    b = LeaderLink(2.0, math.pi, math.pi, 1.0, 0.0)
    v3, w3, status = LL(1.0, 1.0, 0.1)(a, b, 1.0, 2.0)
    assert status == NEAR_SINGULAR
    # Both rows ask for v3 = 1 (hold the leaders' speed); the damped solution is v3 < 1, w3 = 0.
    assert (v3, w3) == pytest.approx((2.0 / (2.0 + 0.04), 0.0), abs=1e-12)


@pytest.mark.parametrize("g13", [0.0, 0.7, -2.5])
@pytest.mark.parametrize("side", [1, -1])
def test_ll_is_continuous_at_the_switch(g13, side):
    sigma, eps, d = 0.2, 1e-9, 0.1
    law = LL(1.0, 1.5, d, sigma=sigma, lam=0.2)
    out = {}
    for tag, s in (("in", sigma * (1 - eps)), ("out", sigma * (1 + eps))):
        g23 = g13 + side * math.asin(s)
        a = LeaderLink(1.2, 2.0, g13, 0.9, 0.3)
        b = LeaderLink(0.8, -2.4, g23, 1.1, -0.2)
        out[tag] = law(a, b, 1.0, 1.0)
    assert out["in"][2] == NEAR_SINGULAR and out["out"][2] == OK
    assert out["in"][0] == pytest.approx(out["out"][0], abs=1e-5)
    assert out["in"][1] * d == pytest.approx(out["out"][1] * d, abs=1e-5)


# =========================================================================== saturation

cmds = st.floats(-100.0, 100.0, allow_nan=False)
bounds = st.floats(0.01, 10.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(cmds, cmds, bounds, bounds)
def test_saturate_curvature_keeps_curvature_and_respects_bounds(v, w, v_max, w_max):
    vs, ws, sat = saturate(v, w, v_max, w_max, "curvature")
    assert abs(vs) <= v_max * (1 + 1e-12)
    assert abs(ws) <= w_max * (1 + 1e-12)
    # Same direction in the (v, w) plane: w / v kept, signs kept, one common factor <= 1.
    assert vs * w == pytest.approx(ws * v, rel=1e-12, abs=1e-12)
    assert vs * v >= 0 and ws * w >= 0
    inside = abs(v) <= v_max and abs(w) <= w_max
    assert sat == (not inside)
    if inside:
        assert (vs, ws) == (v, w)
    else:
        # The factor is the largest allowed: one bound is met with equality.
        assert max(abs(vs) / v_max, abs(ws) / w_max) == pytest.approx(1.0, rel=1e-12)


def test_saturate_curvature_known_answer():
    assert saturate(2.0, 1.0, 1.0, 10.0) == pytest.approx((1.0, 0.5, True))
    assert saturate(0.5, -4.0, 1.0, 2.0) == pytest.approx((0.25, -2.0, True))
    assert saturate(4.0, 8.0, 1.0, 1.0) == pytest.approx((0.5, 1.0, True))
    assert saturate(0.5, 0.5, 1.0, 1.0) == (0.5, 0.5, False)


@settings(max_examples=200, deadline=None)
@given(cmds, cmds, bounds, bounds)
def test_saturate_clip_clips_each_input(v, w, v_max, w_max):
    # The properties of a per-input clip: within bounds, same sign, untouched inside, on the
    # bound outside, and each input independent of the other's value.
    vs, ws, sat = saturate(v, w, v_max, w_max, "clip")
    for raw, out, bound in ((v, vs, v_max), (w, ws, w_max)):
        assert abs(out) <= bound and out * raw >= 0
        assert out == raw if abs(raw) <= bound else abs(out) == bound
    assert saturate(v, 0.0, v_max, w_max, "clip")[0] == vs
    assert saturate(0.0, w, v_max, w_max, "clip")[1] == ws
    assert sat == (vs != v or ws != w)


def test_saturate_clip_known_answer():
    assert saturate(2.0, 1.0, 1.0, 10.0, "clip") == (1.0, 1.0, True)
    assert saturate(-3.0, -5.0, 1.0, 2.0, "clip") == (-1.0, -2.0, True)


@pytest.mark.parametrize("mode", ["curvature", "clip"])
@pytest.mark.parametrize(
    "v, w",
    [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0), (0.0, -math.inf), (math.nan, math.inf)],
)
def test_saturate_non_finite_command_stops_the_robot(mode, v, w):
    assert saturate(v, w, 1.0, 1.0, mode) == (0.0, 0.0, True)
    assert saturate(v, w, math.inf, math.inf, mode) == (0.0, 0.0, True)


@pytest.mark.parametrize("mode", ["curvature", "clip"])
def test_saturate_infinite_limits_pass_through(mode):
    assert saturate(1e6, -1e6, math.inf, math.inf, mode) == (1e6, -1e6, False)


# =========================================================================== invariance


def rotate_translate(p: Pose, alpha: float, tx: float, ty: float) -> Pose:
    c, s = math.cos(alpha), math.sin(alpha)
    return Pose(c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty, wrap(p[2] + alpha))


laws = st.sampled_from(["iol", "linearized", "lqr"])


def make_law(kind: str, d: float):
    if kind == "iol":
        return IOL(2.0, 1.5, d)
    if kind == "linearized":
        return Linearized(10.0, d)
    return LQR((400.0, 400.0), (1.0, 0.01), d, 0.01)


@SETTINGS
@given(laws, poses, poses, speeds, rates, targets, angles, coords, coords, st.booleans())
def test_lphi_follower_command_is_frame_invariant(kind, pl, pf, v1, w1, target, alpha, tx, ty,
                                                  limited):
    assume(l_phi(pl, pf)[0] > 0.3)
    d = 0.1
    limits = Limits(1.0, 2.0) if limited else Limits()
    cmd = LPhiFollower(make_law(kind, d), target, limits=limits).tick(pf, LeaderView(pl, v1, w1))
    pl2, pf2 = rotate_translate(pl, alpha, tx, ty), rotate_translate(pf, alpha, tx, ty)
    cmd2 = LPhiFollower(make_law(kind, d), target, limits=limits).tick(pf2,
                                                                      LeaderView(pl2, v1, w1))
    scale = 1.0 + abs(cmd.v_cmd) + abs(cmd.w_cmd)
    assert cmd2.v == pytest.approx(cmd.v, abs=1e-8 * scale)
    assert cmd2.w == pytest.approx(cmd.w, abs=1e-8 * scale)
    assert cmd2.errors[0] == pytest.approx(cmd.errors[0], abs=1e-9)
    assert abs(wrap(cmd2.errors[1] - cmd.errors[1])) <= 1e-8


@SETTINGS
@given(poses, poses, poses, speeds, rates, speeds, rates, ranges, ranges, angles, coords, coords)
def test_ll_follower_is_frame_and_permutation_invariant(pa, pb, pf, va, wa, vb, wb, la_d, lb_d,
                                                        alpha, tx, ty):
    assume(l_phi(pa, pf)[0] > 0.3 and l_phi(pb, pf)[0] > 0.3)
    d, k = 0.1, 1.3
    views = (LeaderView(pa, va, wa), LeaderView(pb, vb, wb))
    cmd = LLFollower(LL(k, k, d), (la_d, lb_d)).tick(pf, views)
    # Swapping the leaders (and their targets) changes nothing when the gains are equal.
    swapped = LLFollower(LL(k, k, d), (lb_d, la_d)).tick(pf, views[::-1])
    assert swapped.status == cmd.status
    scale = 1.0 + abs(cmd.v_cmd) + abs(cmd.w_cmd)
    assert swapped.v == pytest.approx(cmd.v, abs=1e-9 * scale)
    assert swapped.w == pytest.approx(cmd.w, abs=1e-9 * scale)
    # Moving the whole world changes nothing either (away from the switch threshold).
    a, b = ll_links(pa, pb, pf, va, wa, vb, wb)
    assume(abs(abs(math.sin(b.gamma - a.gamma)) - 0.2) > 1e-6)
    moved = tuple(LeaderView(rotate_translate(p.pose, alpha, tx, ty), p.v, p.w) for p in views)
    cmd2 = LLFollower(LL(k, k, d), (la_d, lb_d)).tick(rotate_translate(pf, alpha, tx, ty), moved)
    assert cmd2.status == cmd.status
    assert cmd2.v == pytest.approx(cmd.v, abs=1e-7 * scale)
    assert cmd2.w == pytest.approx(cmd.w, abs=1e-7 * scale)


def test_a_noise_free_range_is_the_truth_below_the_noisy_floor():
    """The 5 cm floor is for noisy ranges: an exact range below it is kept (its error true)."""
    from swarm.agent.follower import MIN_RANGE

    leader = LeaderView(Pose(0.0, 0.0, 0.0), 0.0, 0.0)
    own = Pose(-0.02, 0.0, 0.0)  # 2 cm behind, inside the noisy floor
    cmd = LPhiFollower(make_law("iol", 0.1), Target(0.3, math.pi)).tick(own, leader)
    assert cmd.errors[0] == pytest.approx(0.02 - 0.3, abs=1e-12)
    noisy = LPhiFollower(make_law("iol", 0.1), Target(0.3, math.pi), range_noise_std=1e-9)
    assert noisy.tick(own, leader).errors[0] == pytest.approx(MIN_RANGE - 0.3)
