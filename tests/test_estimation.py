"""Estimators (swarm.estimation) against analytic oracles.

Oracles: RK4 integration of Eq. 3 (with theta12' = w1 - w2) for the EKF's exact propagation,
the closed-form error dynamics ``expm((A - H C) t)`` of the paper's Luenberger observer
(poles of ``s^2 + h1 s + 2 w1^2``), convergence of the EKF on the paper's Experiment 3
setting, and the exact kinematics for leader prediction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import Phase, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from swarm.agent.follower import LeaderView, LPhiFollower
from swarm.control.iol import IOL
from swarm.estimation.ekf import EKF, propagate
from swarm.estimation.luenberger import Luenberger
from swarm.estimation.prediction import predict_pose
from swarm.model.angles import wrap
from swarm.model.geometry import l_phi, l_phi_rates, place_follower, theta12
from swarm.model.pair import Relative, Target, feedforward, linearization
from swarm.model.unicycle import Pose, step

angles = st.floats(-math.pi, math.pi, allow_nan=False)
speeds = st.floats(-2.0, 2.0, allow_nan=False)
rates = st.floats(-1.5, 1.5, allow_nan=False)


# =========================================================================== propagate vs Eq. 3


def rk4_eq3(l, phi, th12, v1, w1, v2, w2, dt, d, n):
    """Integrate Eq. 3 together with theta12' = w1 - w2 (inputs held)."""

    def f(s):
        ldot, phidot = l_phi_rates(s[0], s[1], s[2], v1, w1, v2, w2, d)
        return np.array([ldot, phidot, w1 - w2])

    y = np.array([l, phi, th12], dtype=float)
    h = dt / n
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 5.0), angles, angles, speeds, rates, speeds, rates,
       st.floats(0.001, 0.2), st.floats(0.0, 0.3))
def test_propagate_matches_rk4_of_eq3(l, phi, th12, v1, w1, v2, w2, dt, d):
    # Keep l away from 0 over the step (Eq. 3's bearing is singular there).
    rel_speed = abs(v1) + abs(v2) + (abs(w1) + abs(w2)) * (d + l)
    if rel_speed * dt > 0.3 * l:
        dt = 0.3 * l / rel_speed
    l1, phi1, th1 = propagate(l, phi, th12, v1, w1, v2, w2, dt, d)
    ref = rk4_eq3(l, phi, th12, v1, w1, v2, w2, dt, d, n=200)
    assert l1 == pytest.approx(ref[0], abs=1e-8)
    assert abs(wrap(phi1 - ref[1])) <= 1e-8
    assert abs(wrap(th1 - ref[2])) <= 1e-12


def test_propagate_known_answer_rigid_translation():
    # Same speed, same heading, no turning: nothing changes.
    l1, phi1, th1 = propagate(1.3, 2.1, 0.0, 0.9, 0.0, 0.9, 0.0, 0.5, 0.1)
    assert (l1, phi1, th1) == pytest.approx((1.3, 2.1, 0.0), abs=1e-12)


def test_propagate_zero_step_is_identity():
    assert propagate(1.3, -2.9, 0.4, 1.0, 0.3, 0.2, -0.1, 0.0, 0.1) == pytest.approx(
        (1.3, -2.9, 0.4), abs=1e-12)


# =========================================================================== Luenberger


def equilibrium_theta12(v1: float, w1: float, target: Target, d: float) -> float | None:
    """theta12 at which u_ss has w_ss = w1: the pair then turns rigidly (exact under ZOH).

    Of the two solutions this is the one where the internal dynamics
    theta12' = w1 - w_ss(theta12) are stable, so rounding does not make the pair drift off.
    """
    a = v1 - target.l * w1 * math.sin(target.phi)
    b = d * w1 + target.l * w1 * math.cos(target.phi)
    c = d * w1
    r = math.hypot(a, b)
    if abs(c) >= 0.99 * r:
        return None  # no rigid turning formation for these parameters
    return math.atan2(a, b) - math.acos(c / r)


def run_luenberger(h1, w1, v1, target, e_hat0, T, dt=0.01, d=0.1):
    """True e = 0 held by u = u_ss; returns times and estimation errors (estimate - truth)."""
    th12_0 = equilibrium_theta12(v1, w1, target, d)
    assert th12_0 is not None
    leader = Pose(0.0, 0.0, 0.3)
    follower = place_follower(leader, target.l, target.phi, leader.theta - th12_0)
    obs = Luenberger(h1, target, d, dt)
    ts, errs, true_e = [], [], []
    for n in range(int(round(T / dt)) + 1):
        l, phi = l_phi(leader, follower)
        th12 = theta12(leader, follower)
        if n == 0:
            obs.update(l, th12, v1, w1)
            # Inject the initial estimation error (the observer would start at e_hat = [y, 0]).
            obs.e_hat = np.array(e_hat0, dtype=float)
            l_hat, phi_hat = target.l + e_hat0[0], target.phi + e_hat0[1]
        else:
            l_hat, phi_hat = obs.update(l, th12, v1, w1)
        ts.append(n * dt)
        errs.append((l_hat - l, wrap(phi_hat - phi)))
        true_e.append((l - target.l, wrap(phi - target.phi)))
        v2, w2 = feedforward(Relative(l, phi, th12, v1, w1), target, d)
        obs.applied(v2, w2)
        leader = step(leader, v1, w1, dt, d)
        follower = step(follower, v2, w2, dt, d)
    return np.array(ts), np.array(errs), np.array(true_e)


def observer_matrix(h1, w1, ld):
    return np.array([[-h1, ld * w1], [-2.0 * w1 / ld, 0.0]])


@pytest.mark.parametrize("h1, w1, ld", [(4.0, 0.7, 1.3), (10.0, 0.5, 1.0), (2.0, -1.2, 0.8)])
def test_luenberger_error_matrix_has_the_papers_poles(h1, w1, ld):
    # The implementation's own one-period transition of the estimation error (y = 0, u0 = 0:
    # e_hat' = (A - H C) e_hat), column by column, has eigenvalues exp(s dt) for the roots s
    # of the paper's s^2 + h1 s + 2 w1^2 (Eq. 24).
    d, dt, th12, v1 = 0.1, 0.01, 0.3, 0.8
    target = Target(ld, 0.9)
    v_ss, w_ss = feedforward(Relative(0.0, 0.0, th12, v1, w1), target, d)
    columns = []
    for basis in np.eye(2):
        obs = Luenberger(h1, target, d, dt)
        obs.update(ld, th12, v1, w1)
        obs.e_hat = basis.copy()
        obs.applied(v_ss, w_ss)
        l_hat, phi_hat = obs.update(ld, th12, v1, w1)
        columns.append((l_hat - ld, phi_hat - target.phi))
    transition = np.array(columns).T
    got = np.sort_complex(np.linalg.eigvals(transition))
    want = np.sort_complex(np.exp(np.roots([1.0, h1, 2 * w1**2]).astype(complex) * dt))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


# Simulation-based property: a failing case is reported without (slow) shrinking.
NO_SHRINK = (Phase.explicit, Phase.reuse, Phase.generate)


@settings(max_examples=12, deadline=None, phases=NO_SHRINK)
@given(st.floats(4.0, 8.0), st.floats(0.5, 1.5), st.booleans(), st.floats(0.5, 1.5),
       st.floats(0.8, 2.0), angles, st.floats(0.05, 0.3), st.floats(-0.5, 0.5))
def test_luenberger_error_decays_with_the_papers_poles(c, w_abs, ccw, v1, ld, phid, de_phi,
                                                       de_l):
    # h1 = c |w1| with c >= 4 keeps both poles real and well apart (h1^2 > 8 w1^2).
    w1 = w_abs if ccw else -w_abs
    h1 = c * w_abs
    target = Target(ld, phid)
    assume(equilibrium_theta12(v1, w1, target, 0.1) is not None)
    T = 6.0
    ts, err, true_e = run_luenberger(h1, w1, v1, target, (de_l * de_phi, de_phi), T)
    # The truth really stays at the formation (so the estimation error is the observer's own).
    assert np.max(np.abs(true_e)) < 1e-9
    # Known answer: the error follows expm((A - H C) t) exactly (exact ZOH, y = 0, u0 = 0).
    F = observer_matrix(h1, w1, ld)
    e0 = err[0]
    for k in (100, 300, 600):
        np.testing.assert_allclose(err[k], expm(F * ts[k]) @ e0, atol=1e-9)
    # And its rate is the slow root of s^2 + h1 s + 2 w1^2.
    slow = max(np.roots([1.0, h1, 2 * w1**2]).real)
    n0, n1 = np.linalg.norm(err[0]), np.linalg.norm(err[-1])
    ratio = n1 / (n0 * math.exp(slow * T))
    assert 1 / 3 < ratio < 3
    t1, t2 = 3.0, 6.0
    k1, k2 = int(round(t1 / 0.01)), int(round(t2 / 0.01))
    rate = math.log(np.linalg.norm(err[k2]) / np.linalg.norm(err[k1])) / (t2 - t1)
    assert rate == pytest.approx(slow, rel=0.1)


@settings(max_examples=50, deadline=None)
@given(st.floats(1.0, 15.0), angles, speeds, rates, st.floats(0.5, 2.0), angles,
       st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5),
       st.floats(-0.5, 0.5))
def test_luenberger_tick_integrates_the_continuous_observer(h1, th12, v1, w1, ld, phid, e1, e2,
                                                            y, du_v, du_w):
    # One period of e_hat' = A e_hat + B u0 + H (y - C e_hat), inputs held, against an
    # independent ODE solver.
    d, dt = 0.1, 0.05
    target = Target(ld, phid)
    obs = Luenberger(h1, target, d, dt)
    obs.update(ld + y, th12, v1, w1)
    obs.e_hat = np.array([e1, e2])
    v_ss, w_ss = feedforward(Relative(0.0, 0.0, th12, v1, w1), target, d)
    obs.applied(v_ss + du_v, w_ss + du_w)
    l_hat, phi_hat = obs.update(123.0, 0.0, 0.0, 0.0)  # the new sample is used next period
    a, b = linearization(Relative(0.0, 0.0, th12, v1, w1), target, d)
    h = np.array([h1, w1 / ld])
    u0 = np.array([du_v, du_w])

    def rhs(_t, e):
        return a @ e + b @ u0 + h * (y - e[0])

    sol = solve_ivp(rhs, (0.0, dt), [e1, e2], method="DOP853", rtol=1e-12, atol=1e-14)
    assert l_hat - ld == pytest.approx(sol.y[0, -1], abs=1e-9)
    assert phi_hat - phid == pytest.approx(sol.y[1, -1], abs=1e-9)


def test_luenberger_starts_at_measured_range_and_desired_bearing():
    target = Target(1.0, math.pi / 4)
    obs = Luenberger(10.0, target, 0.1, 0.01)
    assert obs.update(1.37, 0.2, 1.0, 0.3) == pytest.approx((1.37, math.pi / 4))


def test_luenberger_slow_pole_for_small_turn_rate():
    # docs/design.md: with w1 small the bearing pole is ~ 2 w1^2 / h1 (Eq. 24).
    h1, w1 = 10.0, 0.05
    slow = max(np.roots([1.0, h1, 2 * w1**2]).real)
    assert slow == pytest.approx(-2 * w1**2 / h1, rel=1e-3)
    ts, err, _ = run_luenberger(h1, w1, 1.0, Target(1.0, math.pi / 4), (0.0, 0.2), 5.0)
    # After the fast transient the bearing error has barely moved.
    assert abs(err[-1, 1]) == pytest.approx(0.2 * math.exp(slow * 5.0), rel=0.05)


# =========================================================================== EKF


EXP2_FOLLOWER = Pose(-0.6, 0.85, math.pi / 3)  # docs/design.md section 3 (ERRATUM: y2 = +0.85)


def run_exp3_ekf(seed: int, T: float = 30.0, dt: float = 0.01, phi_d: float = math.pi / 4,
                 follower: Pose = EXP2_FOLLOWER):
    """Paper Exp 3 setting (docs/design.md section 3) with the EKF and the IOL law.

    Returns the per-tick estimation errors (estimate - truth of l, wrapped phi), the initial and
    final covariances, the first estimate, the target and the bearing estimates.
    """
    d, var = 0.1, 0.2
    target = Target(1.0, phi_d)
    ekf = EKF((1e-4, 1e-4), (0.2, 1.0), var, target.phi, d, dt)
    brain = LPhiFollower(IOL(2.0, 2.0, d), target, ekf, math.sqrt(var),
                         rng=np.random.default_rng(seed))
    leader = Pose(0.0, 0.0, math.pi / 4)
    p0 = ekf.covariance
    est_err, est_first, phi_hats = [], None, []
    for n in range(int(round(T / dt)) + 1):
        t = n * dt
        v1, w1 = 1 + 0.5 * math.cos(0.5 * t), 0.5 * math.sin(0.5 * t)
        l, phi = l_phi(leader, follower)
        cmd = brain.tick(follower, LeaderView(leader, v1, w1))
        if n == 0:
            est_first = cmd.estimate
        est_err.append((cmd.estimate[0] - l, wrap(cmd.estimate[1] - phi)))
        phi_hats.append(cmd.estimate[1])
        leader = step(leader, v1, w1, dt, d)
        follower = step(follower, cmd.v, cmd.w, dt, d)
    return np.array(est_err), p0, ekf.covariance, est_first, target, np.array(phi_hats)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ekf_converges_on_noisy_range(seed):
    err, p0, p_end, first, target, _ = run_exp3_ekf(seed)
    assert first[1] == target.phi  # phi_hat(0) = phi_d
    tail = err[-1000:]  # last 10 s
    rms = np.sqrt(np.mean(tail**2, axis=0))
    assert rms[0] < 0.05 and rms[1] < 0.05, rms
    # The initial bearing error (about 0.6 rad) is not what the filter ends with.
    assert abs(err[0, 1]) > 0.5
    # The covariance shrinks, and stays symmetric positive definite.
    assert np.all(np.diag(p_end) < 0.05 * np.diag(p0))
    assert np.allclose(p_end, p_end.T)
    assert np.all(np.linalg.eigvalsh(p_end) > 0)


def test_ekf_bearing_estimate_stays_wrapped_across_the_seam():
    # Follower straight behind (phi_d = pi): the bearing and its estimate cross +-pi all the time.
    follower = Pose(-1.1 * math.cos(math.pi / 4), -1.1 * math.sin(math.pi / 4), math.pi / 4)
    err, *_, phi_hats = run_exp3_ekf(0, T=20.0, phi_d=math.pi, follower=follower)
    assert np.any(phi_hats > 3.0) and np.any(phi_hats < -3.0)  # it does cross the seam
    assert np.all(phi_hats > -math.pi) and np.all(phi_hats <= math.pi)
    rms = np.sqrt(np.mean(err[-1000:] ** 2, axis=0))
    assert rms[0] < 0.05 and rms[1] < 0.1, rms


def test_ekf_first_estimate_is_measured_range_and_desired_bearing():
    ekf = EKF((1e-4, 1e-4), (0.2, 1.0), 0.2, 0.7, 0.1, 0.01)
    assert ekf.update(1.25, 0.3, 1.0, 0.2) == pytest.approx((1.25, 0.7))


def test_ekf_negative_first_range_does_not_flip_the_bearing():
    # With the paper's range variance 0.2 and l(0) = 1.04, z(0) < 0 has probability ~1%
    # (e.g. seed 125 of run_exp3_ekf): the bearing estimate then starts about pi off.
    ekf = EKF((1e-4, 1e-4), (0.2, 1.0), 0.2, math.pi / 4, 0.1, 0.01)
    ekf.update(-0.1, 0.0, 1.0, 0.0)
    ekf.applied(1.0, 0.0)  # both robots drive straight at the same speed: nothing changes
    _, phi_hat = ekf.update(1.0, 0.0, 1.0, 0.0)
    assert abs(wrap(phi_hat - math.pi / 4)) < 0.5


def test_ekf_prediction_step_uses_the_exact_propagation():
    # With a huge measurement variance the update barely moves the state, so one tick of the
    # filter is the exact propagation of the previous estimate over the held inputs.
    d, dt = 0.1, 0.05
    ekf = EKF((0.0, 0.0), (1e-6, 1e-6), 1e12, 2.0, d, dt)
    ekf.update(1.5, 0.4, 1.0, 0.3)
    ekf.applied(0.8, -0.5)
    l1, phi1 = ekf.update(0.0, 0.9, 5.0, 5.0)
    exp_l, exp_phi, _ = propagate(1.5, 2.0, 0.4, 1.0, 0.3, 0.8, -0.5, dt, d)
    assert (l1, phi1) == pytest.approx((exp_l, exp_phi), abs=1e-9)


# =========================================================================== prediction

poses = st.builds(Pose, st.floats(-20, 20), st.floats(-20, 20), angles)


@settings(max_examples=100, deadline=None)
@given(poses, speeds, rates, st.floats(0.0, 0.5))
def test_predict_pose_age_zero_is_identity(pose, v, w, d):
    out = predict_pose(pose, v, w, 0.0, d)
    assert tuple(out) == tuple(pose)
    assert isinstance(out, Pose)
    assert tuple(predict_pose(pose, v, w, -0.2, d)) == tuple(pose)


@settings(max_examples=40, deadline=None)
@given(poses, speeds, rates, st.floats(1e-3, 2.0), st.floats(0.0, 0.5))
def test_predict_pose_solves_the_kinematics_with_inputs_held(pose, v, w, age, d):
    # Oracle: Eq. 1 integrated by an independent ODE solver over the age, inputs held.
    def rhs(_t, s):
        return [v * math.cos(s[2]) - d * w * math.sin(s[2]),
                v * math.sin(s[2]) + d * w * math.cos(s[2]), w]

    sol = solve_ivp(rhs, (0.0, age), list(pose), method="DOP853", rtol=1e-12, atol=1e-12)
    x, y, th = predict_pose(pose, v, w, age, d)
    assert (x, y) == pytest.approx((sol.y[0, -1], sol.y[1, -1]), abs=1e-8)
    assert wrap(th - sol.y[2, -1]) == pytest.approx(0.0, abs=1e-8)


def test_predict_pose_known_answer():
    p = predict_pose(Pose(0.0, 0.0, 0.0), 2.0, 0.0, 0.25, 0.1)
    assert tuple(p) == pytest.approx((0.5, 0.0, 0.0))


# =========================================================================== EKF Jacobian


def _ekf_jacobian(l, phi, th12, v1, w1, v2, w2, dt, d):
    """The state-transition Jacobian the EKF uses for one period from ``(l, phi)``."""
    ekf = EKF((1e-5, 1e-5), (0.2, 1.0), 0.2, phi, d, dt)
    ekf.update(l, th12, v1, w1)
    ekf.kf.x = np.array([[l], [phi]])
    ekf.applied(v2, w2)
    ekf.update(l, th12, v1, w1)
    return ekf.kf.F.copy()


def _fd_jacobian(l, phi, th12, v1, w1, v2, w2, dt, d, h=1e-6):
    """Central finite differences of the EKF's own propagation, d(l1, phi1)/d(l, phi)."""
    cols = []
    for dl, dp in ((h, 0.0), (0.0, h)):
        a = propagate(l + dl, phi + dp, th12, v1, w1, v2, w2, dt, d)
        b = propagate(l - dl, phi - dp, th12, v1, w1, v2, w2, dt, d)
        cols.append(((a[0] - b[0]) / (2 * h), wrap(a[1] - b[1]) / (2 * h)))
    return np.array(cols).T


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 3.0), angles, angles, speeds, rates, speeds, rates)
def test_ekf_jacobian_matches_finite_differences_of_its_propagation(l, phi, th12, v1, w1, v2,
                                                                    w2):
    # The EKF linearizes its exact propagation as F = I + dt J: first order in dt, so the
    # gap to the true Jacobian is O(dt^2), and halving dt quarters it.
    d = 0.1
    gaps = []
    for dt in (0.01, 0.005):
        args = (l, phi, th12, v1, w1, v2, w2, dt, d)
        gap = np.abs(_ekf_jacobian(*args) - _fd_jacobian(*args)).max()
        scale = 1.0 + (abs(v1) + abs(v2) + abs(w1) + abs(w2)) ** 2 / l**2
        assert gap <= 10 * scale * dt**2, (gap, dt)
        gaps.append(gap)
    if gaps[0] > 1e-7:  # above finite-difference noise
        assert gaps[1] / gaps[0] == pytest.approx(0.25, abs=0.08)


def test_ekf_innovation_is_consistent_on_exp3_and_reaches_telemetry():
    # NIS = y^2 / S of a consistent filter is chi-square(1): mean 1, 5 % above 3.84. An EKF
    # whose R or P were off by a factor of two would be far outside these bands.
    from swarm import config as cfg
    from swarm.sim.engine import simulate
    from swarm.wire.messages import Telemetry
    from tests.conftest import ROOT

    tel: list[Telemetry] = []
    c = cfg.load_config(ROOT / "configs" / "paper" / "exp3-ekf.toml")
    simulate(c, sink=lambda m: tel.append(m) if isinstance(m, Telemetry) and m.robot == "r2"
             else None)
    nis = np.array([m.nis for m in tel if m.t > 10.0])
    # The paper's configs tick every robot on one grid (phase_step = 0): 10.01 ... 40 s.
    assert len(nis) == 3000 and all(m.innovation is not None for m in tel[1:])
    assert 0.85 < nis.mean() < 1.15
    assert 0.03 < np.mean(nis > 3.841) < 0.08
    luenberger = cfg.load_config(ROOT / "configs" / "paper" / "exp3.toml")
    tel.clear()
    simulate(cfg.with_overrides(luenberger, duration=1.0),
             sink=lambda m: tel.append(m) if isinstance(m, Telemetry) and m.robot == "r2"
             else None)
    assert tel[-1].innovation is not None and tel[-1].nis is None  # no covariance, no NIS
