"""One kernel, two kinds of numbers: every law, observer and kinematic step gives on arrays over
runs what it gives on each run's floats, and the batch EKF is filterpy's EKF step by step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.control.iol import IOL
from swarm.control.linearized import Linearized
from swarm.control.ll import LL, LeaderLink
from swarm.control.lqr import LQR
from swarm.control.saturation import saturate
from swarm.estimation.ekf import EKF
from swarm.estimation.ekf_batch import BatchEKF
from swarm.estimation.luenberger import Luenberger, zoh_pair
from swarm.estimation.prediction import predict_pose
from swarm.model.pair import Relative, Target
from swarm.model.unicycle import Pose, advance, step

R = 64
TIGHT = dict(rtol=1e-12, atol=1e-12)  # math and numpy may differ in the last place of cos, sin
# Over 200 ticks rounding differences (summation order, last places of sin and cos) grow
# through the weakly observable bearing to ~1e-10; filterpy against itself in scalar and
# numpy arithmetic differs as much.
EKF_ROUNDING = 1e-8


@pytest.fixture
def rng():
    return np.random.default_rng(2026)


def _rel(rng, n=R):
    return Relative(rng.uniform(0.3, 3.0, n), rng.uniform(-np.pi, np.pi, n),
                    rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 2, n), rng.uniform(-2, 2, n))


def _runs(rel, i):
    return Relative(*(float(x[i]) for x in rel))


def test_step_on_arrays_is_step_on_each_run(rng):
    x, y, th = rng.normal(size=(3, R))
    v, w = rng.normal(size=(2, R))
    w[:8] = 0.0  # the straight-line limit
    dt = rng.uniform(0, 0.1, R)
    got = advance(x, y, th, v, w, dt, 0.1, np)
    for i in range(R):
        want = step(Pose(x[i], y[i], th[i]), v[i], w[i], dt[i], 0.1)
        np.testing.assert_allclose([g[i] for g in got], want, **TIGHT)


@pytest.mark.parametrize("make", [
    lambda xp, n: IOL(np.full(n, 2.0) if xp is np else 2.0, 3.0, 0.1, xp),
    lambda xp, n: Linearized(np.linspace(1, 5, n) if xp is np else None, 0.1, xp),
])
def test_l_phi_laws_on_arrays_are_the_law_on_each_run(rng, make):
    rel, target = _rel(rng), Target(1.2, 2.5)
    batch = make(np, R)
    got = batch(rel, target)
    for i in range(R):
        gain = batch.k1[i] if isinstance(batch, IOL) else batch.a[i]
        law = IOL(gain, 3.0, 0.1) if isinstance(batch, IOL) else Linearized(gain, 0.1)
        np.testing.assert_allclose([g[i] for g in got], law(_runs(rel, i), target), **TIGHT)


def test_ll_on_arrays_takes_each_runs_branch(rng):
    def links():
        return LeaderLink(*(rng.uniform(-3, 3, R) for _ in range(5)))

    a, b = links(), links()
    b = b._replace(gamma=a.gamma + rng.choice([0.01, 0.1, 1.0, 3.1], R))  # both branches
    v, w, near = LL(1.0, 2.0, 0.1, xp=np)(a, b, 1.0, 1.5)
    assert near.any() and (~near).any()
    for i in range(R):
        one = LL(1.0, 2.0, 0.1)(LeaderLink(*(float(x[i]) for x in a)),
                                 LeaderLink(*(float(x[i]) for x in b)), 1.0, 1.5)
        np.testing.assert_allclose((v[i], w[i]), one[:2], **TIGHT)
        assert one[2] == ("near-singular" if near[i] else "ok")


@pytest.mark.parametrize("mode", ["curvature", "clip"])
def test_saturate_on_arrays_is_saturate_on_each_run(rng, mode):
    v, w = rng.normal(0, 2, R), rng.normal(0, 5, R)
    v[0], w[1], v[2] = np.nan, np.inf, 0.0
    vmax, wmax = rng.choice([0.5, 1.0, np.inf], R), rng.choice([2.0, np.inf], R)
    with np.errstate(invalid="ignore"):  # the NaN run's unused products
        got = saturate(v, w, vmax, wmax, mode, np)
    for i in range(R):
        assert tuple(g[i] for g in got) == saturate(float(v[i]), float(w[i]), float(vmax[i]),
                                                    float(wmax[i]), mode)


def test_lqr_on_arrays_is_lqr_on_each_run_tick_by_tick(rng):
    target, d, dt = Target(1.0, 2.6), 0.1, 0.01
    q = (np.full(R, 400.0), rng.uniform(100, 800, R))
    batch = LQR(q, (1.0, 0.01), d, dt, np)
    alone = [LQR((400.0, float(q[1][i])), (1.0, 0.01), d, dt) for i in range(R)]
    rel = _rel(rng)
    for _ in range(5):  # the first tick solves the Riccati equation, the next refine it
        rel = rel._replace(theta12=rel.theta12 + rng.normal(0, 0.02, R),
                           w1=rel.w1 + rng.normal(0, 0.02, R))
        got = batch(rel, target)
        for i in range(R):
            assert (got[0][i], got[1][i]) == pytest.approx(alone[i](_runs(rel, i), target),
                                                           rel=1e-9, abs=1e-9)


def test_luenberger_on_arrays_with_a_mask_is_each_run_alone(rng):
    target, d, dt = Target(1.0, 2.6), 0.1, 0.01
    h1 = rng.uniform(2, 15, R)
    batch = Luenberger(h1, target, d, dt, np)
    alone = [Luenberger(float(h1[i]), target, d, dt) for i in range(R)]
    for tick in range(30):
        z, th12, v1, w1, v2, w2 = rng.normal(1, 0.3, (6, R))
        active = rng.random(R) < (0.3 if tick < 3 else 0.8)  # some runs start late, some skip
        got = batch.update(z, th12, v1, w1, active)
        batch.applied(v2, w2)
        for i in np.flatnonzero(active):
            want = alone[i].update(z[i], th12[i], v1[i], w1[i])
            assert (got[0][i], got[1][i]) == pytest.approx(want, rel=1e-12, abs=1e-12)
        for i in range(R):
            alone[i].applied(v2[i], w2[i])



def test_the_observers_zoh_gives_a_run_the_same_bits_in_any_batch(rng):
    """Each run sums its own number of series levels; the others' levels must leave it be:
    same values and the same signs of zero (a straight leader, w1 = +-0, makes exact zeros),
    and a diverged run's NaN does not depend on its neighbours either."""
    def flat(res):
        phi, gamma = res
        return [np.asarray(e, float) for e in (*phi, *gamma[0], *gamma[1])]

    for dt in (0.001, 0.01, 0.05):
        w1 = rng.normal(0, 2, R) * (rng.random(R) > 0.3)
        w1[::7] = -0.0
        h1 = rng.uniform(1, 40, R)  # spreads the series' degree over the runs
        f = [-h1, 1.0 * w1, -2.0 * w1, 0.0 * w1]
        f[1][5] = np.inf
        f[1][6] = np.nan
        g = ((np.cos(w1), 0.1 * np.sin(w1), h1), (-np.sin(w1), 0.1 * np.cos(w1), w1))
        with np.errstate(invalid="ignore", over="ignore"):  # the diverged runs' inf and NaN
            together = flat(zoh_pair(tuple(f), g, dt, np))
            lone = [flat(zoh_pair(tuple(e[i:i + 1] for e in f),
                                  tuple(tuple(e[i:i + 1] for e in row) for row in g), dt, np))
                    for i in range(R)]
        for i, alone in enumerate(lone):
            for a, b in zip(together, alone, strict=True):
                assert np.array_equal(a[i:i + 1], b, equal_nan=True), (dt, i)
                assert np.signbit(a[i]) == np.signbit(b[0]) or np.isnan(b[0]), (dt, i)


def test_batch_ekf_is_filterpys_ekf_step_by_step(rng):
    d, dt, phi0 = 0.1, 0.01, 2.6
    q, p0, r = (0.01, 0.05), (0.04, 0.5), rng.choice([0.0, 1e-4, 0.01], R)
    batch = BatchEKF(q, p0, r, phi0, d, dt, np)
    alone = [EKF(q, p0, float(r[i]), phi0, d, dt) for i in range(R)]
    # Inputs that drift as a formation's do (a filter fed noise for inputs is ill-conditioned
    # enough for rounding to grow, in filterpy as here).
    walk = rng.normal(0, 0.3, (5, R))
    for tick in range(200):
        walk += rng.normal(0, 0.01, (5, R))
        th12, v1, w1, v2, w2 = walk + np.array([[0.3], [1.0], [0.2], [1.0], [0.2]])
        z = 1.0 + rng.normal(0, 0.05, R)
        active = rng.random(R) < (0.5 if tick < 3 else 0.9)
        got = batch.update(z, th12, v1, w1, active)
        batch.applied(v2, w2)
        for i in np.flatnonzero(active):
            want = alone[i].update(float(z[i]), th12[i], v1[i], w1[i])
            assert (got[0][i], got[1][i]) == pytest.approx(want, rel=EKF_ROUNDING, abs=1e-12)
            if alone[i].innovation is not None:
                y, nis = alone[i].innovation
                assert batch.innovation[0][i] == pytest.approx(y, rel=EKF_ROUNDING, abs=1e-9)
                assert batch.innovation[1][i] == pytest.approx(nis, rel=EKF_ROUNDING, abs=1e-9)
            p = alone[i].covariance
            np.testing.assert_allclose([c[i] for c in batch.covariance],
                                       [p[0, 0], p[0, 1], p[1, 1]], rtol=EKF_ROUNDING,
                                       atol=1e-15)
        for i in range(R):
            alone[i].applied(v2[i], w2[i])


def test_prediction_on_arrays_keeps_fresh_samples_exactly(rng):
    x, y, th, v, w = rng.normal(size=(5, R))
    age = rng.choice([0.0, -0.01, 0.02, 0.3], R)
    got = predict_pose(Pose(x, y, th), v, w, age, 0.1, np)
    for i in range(R):
        want = predict_pose(Pose(x[i], y[i], th[i]), v[i], w[i], age[i], 0.1)
        np.testing.assert_allclose([g[i] for g in got], want, **TIGHT)
        if age[i] <= 0:
            assert (got[0][i], got[1][i], got[2][i]) == (x[i], y[i], th[i])
    assert math.isfinite(float(got[0][0]))
