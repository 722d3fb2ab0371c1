"""Link impairment (swarm.wire.impairment): loss models, delay distribution, determinism, threads.

Every statistical test is seeded (so deterministic) and compares against a bound derived from
the model (binomial / Markov-chain standard errors, KS tests), so a wrong model fails.
"""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import pytest
from scipy import stats

from swarm.config import GilbertElliott as GEConfig
from swarm.config import Link
from swarm.wire.impairment import (
    Bernoulli,
    GilbertElliott,
    Impairment,
    LossModel,
    link_rng,
    schedule,
)

INF = math.inf


def losses(model: LossModel, n: int) -> np.ndarray:
    """``n`` successive loss decisions of ``model`` as a 0/1 array."""
    return np.fromiter((model.lost() for _ in range(n)), dtype=np.int8, count=n)


def lag1(x: np.ndarray) -> float:
    """Lag-1 sample autocorrelation."""
    x = x.astype(float) - x.mean()
    return float(np.dot(x[:-1], x[1:]) / np.dot(x, x))


def ge_theory(ge: GilbertElliott) -> tuple[float, float, float]:
    """(stationary loss, variance of the long-run mean times n, lag-1 correlation) of the losses.

    L_t = Bernoulli(loss of S_t); Cov(L_0, L_k) = d^2 pi_g pi_b lam^k for k >= 1 with
    d = loss_bad - loss_good and lam = 1 - p_gb - p_bg.
    """
    pb = ge.stationary_bad
    pg = 1.0 - pb
    mu = ge.stationary_loss
    var = mu * (1.0 - mu)
    d = ge.loss_bad - ge.loss_good
    lam = 1.0 - ge.p_gb - ge.p_bg
    cov1 = d * d * pg * pb * lam
    asym = var + 2.0 * d * d * pg * pb * lam / (1.0 - lam)
    return mu, asym, cov1 / var


# ---------------------------------------------------------------------------------- Bernoulli


@pytest.mark.parametrize("p", [0.02, 0.1, 0.5])
def test_bernoulli_rate_within_4_sigma(p):
    n = 20_000
    x = losses(Bernoulli(p, np.random.default_rng(1)), n)
    sigma = math.sqrt(p * (1 - p) / n)
    assert abs(x.mean() - p) < 4 * sigma


def test_bernoulli_extremes_and_protocol():
    rng = np.random.default_rng(0)
    assert not losses(Bernoulli(0.0, rng), 1000).any()
    assert losses(Bernoulli(1.0, rng), 1000).all()
    assert isinstance(Bernoulli(0.1, rng), LossModel)
    assert isinstance(GilbertElliott(0.1, 0.1, 0.0, 1.0, rng), LossModel)
    with pytest.raises(ValueError):
        Bernoulli(1.5, rng)
    with pytest.raises(ValueError):
        GilbertElliott(0.1, -0.1, 0.0, 1.0, rng)


def test_bernoulli_through_impairment_counts():
    n = 20_000
    imp = Impairment(0.0, 0.0, Bernoulli(0.3, np.random.default_rng(5)), np.random.default_rng(6),
                     max_pending=n)
    kept = [i for i in range(n) if imp.offer(i, 0.0)]
    assert imp.offered == n and imp.dropped == n - len(kept) and imp.pending == len(kept)
    sigma = math.sqrt(0.3 * 0.7 / n)
    assert abs(imp.dropped / n - 0.3) < 4 * sigma
    assert imp.due(0.0) == kept  # the survivors, in offer order (equal delivery times)
    assert imp.pending == 0 and imp.delivered == len(kept) and imp.overflow == 0


# ---------------------------------------------------------------------------- Gilbert-Elliott


def test_gilbert_elliott_properties():
    ge = GilbertElliott(0.05, 0.25, 0.02, 0.8, np.random.default_rng(0))
    assert ge.stationary_bad == pytest.approx(0.05 / 0.30)
    assert ge.stationary_loss == pytest.approx((0.25 * 0.02 + 0.05 * 0.8) / 0.30)
    assert ge.mean_burst == pytest.approx(4.0)
    assert GilbertElliott(0.1, 0.0, 0, 1, ge.rng).mean_burst == INF
    assert GilbertElliott(0.0, 0.0, 0.1, 1, ge.rng).stationary_loss == pytest.approx(0.1)


@pytest.mark.parametrize(
    "p_gb, p_bg, loss_good, loss_bad",
    [(0.05, 0.25, 0.02, 0.8), (0.01, 0.1, 0.0, 1.0), (0.2, 0.3, 0.1, 0.5)],
)
def test_gilbert_elliott_loss_rate_is_stationary_loss(p_gb, p_bg, loss_good, loss_bad):
    ge = GilbertElliott(p_gb, p_bg, loss_good, loss_bad, np.random.default_rng(11))
    n = 200_000
    x = losses(ge, n)
    mu, asym, _ = ge_theory(ge)
    assert mu == pytest.approx(ge.stationary_loss)
    assert abs(x.mean() - mu) < 4 * math.sqrt(asym / n)


def test_gilbert_elliott_mean_burst_length():
    ge = GilbertElliott(0.05, 0.2, 0.0, 1.0, np.random.default_rng(3))
    x = losses(ge, 200_000)
    # lengths of runs of consecutive losses (drop a run cut by the end of the record)
    edges = np.diff(np.concatenate(([0], x, [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    runs = (ends - starts)[:-1] if x[-1] else ends - starts
    assert len(runs) > 5000
    # geometric(p_bg): mean 1/p_bg, sd sqrt(1 - p_bg)/p_bg
    se = math.sqrt(1 - ge.p_bg) / ge.p_bg / math.sqrt(len(runs))
    assert abs(runs.mean() - ge.mean_burst) < 4 * se
    assert abs(runs.mean() / ge.mean_burst - 1) < 0.05
    # and the runs are geometric: P(length == 1) = p_bg
    assert abs(np.mean(runs == 1) - ge.p_bg) < 4 * math.sqrt(ge.p_bg * (1 - ge.p_bg) / len(runs))


def test_gilbert_elliott_is_bursty_unlike_bernoulli():
    n = 100_000
    ge = GilbertElliott(0.05, 0.2, 0.02, 0.9, np.random.default_rng(4))
    x_ge = losses(ge, n)
    x_b = losses(Bernoulli(ge.stationary_loss, np.random.default_rng(4)), n)
    _, _, rho = ge_theory(ge)
    r_ge, r_b = lag1(x_ge), lag1(x_b)
    assert abs(r_b) < 4 / math.sqrt(n)  # i.i.d.: no correlation
    assert r_ge > 0.5 > r_b + 0.4  # clearly bursty
    assert abs(r_ge - rho) < 0.03  # and as much as the chain predicts


def test_gilbert_elliott_transitions_before_drawing_the_loss():
    # p_gb = 1: the very first sample is already in the bad state, and lost.
    ge = GilbertElliott(1.0, 0.0, 0.0, 1.0, np.random.default_rng(0))
    assert not ge.bad
    assert ge.lost() and ge.bad
    # p_bg = 1 from bad: back to good on the next sample, not lost.
    ge = GilbertElliott(1.0, 1.0, 0.0, 1.0, np.random.default_rng(0))
    assert losses(ge, 6).tolist() == [1, 0, 1, 0, 1, 0]


def test_gilbert_elliott_draws_two_uniforms_per_sample():
    rng = np.random.default_rng(9)
    ge = GilbertElliott(0.3, 0.4, 0.1, 0.7, rng)
    ref = np.random.default_rng(9)
    bad = False
    for _ in range(500):
        u_t, u_l = ref.random(), ref.random()
        bad = (u_t >= 0.4) if bad else (u_t < 0.3)
        assert ge.lost() == (u_l < (0.7 if bad else 0.1))
        assert ge.bad == bad


# --------------------------------------------------------------------------------------- delay


def scheduled(imp: Impairment, n: int, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Offer ``n`` items at ``now = i * dt``; return (offer times, delivery times) of kept ones."""
    for i in range(n):
        imp.offer(i, i * dt)
    pairs = imp.due_timed(INF)
    idx = np.array([item for _, item in pairs])
    at = np.array([a for a, _ in pairs])
    return idx * dt, at


def test_delay_is_gaussian_latency_plus_jitter():
    n = 5000
    t0, at = scheduled(Impairment(0.1, 0.02, None, np.random.default_rng(21)), n)
    d = at - t0
    assert len(d) == n
    assert abs(d.mean() - 0.1) < 4 * 0.02 / math.sqrt(n)
    assert abs(d.std(ddof=1) / 0.02 - 1) < 4 / math.sqrt(2 * n)
    assert stats.kstest(d, stats.norm(loc=0.1, scale=0.02).cdf).pvalue > 0.001
    # a wrong jitter is detected
    assert stats.kstest(d, stats.norm(loc=0.1, scale=0.025).cdf).pvalue < 0.001


def test_delay_is_clipped_at_zero():
    latency, jitter, n = 0.01, 0.02, 20_000
    t0, at = scheduled(Impairment(latency, jitter, None, np.random.default_rng(22)), n)
    d = at - t0
    assert (d >= 0).all()
    zero = d == 0.0
    p0 = stats.norm.cdf(-latency / jitter)
    assert abs(zero.mean() - p0) < 4 * math.sqrt(p0 * (1 - p0) / n)
    pos = stats.truncnorm(-latency / jitter, np.inf, loc=latency, scale=jitter)
    assert stats.kstest(d[~zero], pos.cdf).pvalue > 0.001


def test_constant_latency_is_exact_and_consumes_no_randomness():
    rng = np.random.default_rng(23)
    state = rng.bit_generator.state
    imp = Impairment(0.05, 0.0, None, rng)
    now = [0.0, 0.013, 1.7, 123.456]
    for i, t in enumerate(now):
        assert imp.offer(i, t)
    pairs = imp.due_timed(INF)
    assert [a for a, _ in pairs] == [t + 0.05 for t in now]
    assert rng.bit_generator.state == state
    imp.offer("x", 2.0)
    assert imp.due(math.nextafter(2.05, 0)) == []
    assert imp.due(2.05) == ["x"]


def test_nothing_is_delivered_early_and_due_is_in_delivery_order():
    n, dt, step = 3000, 1e-3, 2.5e-4
    # twins: same seed, same offers -> same schedule; read one at once, poll the other
    twin = Impairment(0.03, 0.02, None, np.random.default_rng(24))
    imp = Impairment(0.03, 0.02, None, np.random.default_rng(24))
    for i in range(n):
        twin.offer(i, i * dt)
        imp.offer(i, i * dt)
    sched = {item: at for at, item in twin.due_timed(INF)}
    got, when = [], []
    t = 0.0
    while imp.pending:
        for item in imp.due(t):
            got.append(item)
            when.append(t)
        t += step
    assert sorted(got) == list(range(n))
    at = np.array([sched[i] for i in got])
    when = np.array(when)
    assert (at <= when).all()  # never before its time
    assert (when - at < step + 1e-12).all()  # and on the first poll after it
    assert (np.diff(at) >= 0).all()  # in delivery order, across and within calls
    # the jitter (sd 20 ms >> 1 ms spacing) reorders samples, as netem does
    assert (np.diff(got) < 0).any()


def test_due_timed_never_returns_future_items():
    imp = Impairment(0.2, 0.1, None, np.random.default_rng(25))
    for i in range(2000):
        imp.offer(i, i * 1e-3)
        if i % 7 == 0:
            now = i * 1e-3
            assert all(a <= now for a, _ in imp.due_timed(now))
    nd = imp._heap[0][0] if imp._heap else None  # the earliest pending delivery time
    assert nd is not None and imp.due(math.nextafter(nd, 0)) == [] and imp.due(nd)


def test_equal_delivery_times_keep_offer_order():
    imp = Impairment(0.0, 0.0, None, np.random.default_rng(0))
    for i in range(100):
        imp.offer(i, 1.0)
    assert imp.due(1.0) == list(range(100))


def test_queue_bound_refuses_newest():
    imp = Impairment(1.0, 0.0, None, np.random.default_rng(0), max_pending=10)
    accepted = [imp.offer(i, 0.0) for i in range(15)]
    assert accepted == [True] * 10 + [False] * 5
    s = imp.stats()
    assert (s.offered, s.dropped, s.delivered, s.pending, s.overflow) == (15, 5, 0, 10, 5)
    assert imp.due(1.0) == list(range(10))
    assert imp.offer(99, 1.0)


# --------------------------------------------------------------------------------- determinism


def trace(rng: np.random.Generator, n: int = 3000) -> list[tuple[bool, float]]:
    link = Link(latency=0.05, jitter=0.01, burst=GEConfig(p_gb=0.05, p_bg=0.3, loss_bad=0.9))
    imp = Impairment.from_link(link, rng)
    out = []
    for i in range(n):
        now = i * 0.01
        kept = imp.offer(i, now)
        out.append((not kept, math.nan))
        for at, item in imp.due_timed(now):
            out[item] = (False, at)
    for at, item in imp.due_timed(INF):
        out[item] = (False, at)
    return out


def test_same_seed_same_trace():
    a, b = trace(link_rng(7, 2, 0)), trace(link_rng(7, 2, 0))
    assert [x[0] for x in a] == [x[0] for x in b]
    assert np.array_equal([x[1] for x in a], [x[1] for x in b], equal_nan=True)
    assert 0 < sum(x[0] for x in a) < len(a)


@pytest.mark.parametrize("other", [(8, 2, 0), (7, 3, 0), (7, 2, 1), (7, 0, 2)])
def test_different_stream_different_trace(other):
    a, b = trace(link_rng(7, 2, 0)), trace(link_rng(*other))
    assert [x[0] for x in a] != [x[0] for x in b]
    assert not np.array_equal([x[1] for x in a], [x[1] for x in b], equal_nan=True)


def test_link_rng_streams_are_independent():
    a = link_rng(1, 2, 3).random(50_000)
    b = link_rng(1, 3, 2).random(50_000)
    c = np.random.default_rng([1, 2]).random(50_000)  # a sensor-style stream of the same seed
    for x, y in [(a, b), (a, c)]:
        assert abs(np.corrcoef(x, y)[0, 1]) < 4 / math.sqrt(len(x))
    with pytest.raises(ValueError):
        link_rng(-1, 0, 1)


# --------------------------------------------------------------------------------------- threads


def test_thread_safety_producer_consumer():
    n = 50_000
    imp = Impairment(2e-4, 2e-4, Bernoulli(0.1, np.random.default_rng(31)),
                     np.random.default_rng(32))
    accepted: list[int] = []
    delivered: list[int] = []
    bad_snapshots: list[tuple] = []
    done = threading.Event()

    def producer():
        for i in range(n):
            if imp.offer(i, time.monotonic()):
                accepted.append(i)
        done.set()

    def consumer():
        while not done.is_set():
            delivered.extend(imp.due(time.monotonic()))
            s = imp.stats()
            if s.offered != s.dropped + s.delivered + s.pending:
                bad_snapshots.append(s)

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # force frequent thread switches
    try:
        threads = [threading.Thread(target=producer), threading.Thread(target=consumer)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(timeout=30)
        assert not any(th.is_alive() for th in threads)
    finally:
        sys.setswitchinterval(old)
    s = imp.stats()
    assert not bad_snapshots
    assert s.offered == n == s.dropped + s.delivered + s.pending
    assert s.delivered == len(delivered) and s.pending == len(accepted) - len(delivered)
    assert len(delivered) > 0.1 * n  # the consumer really ran concurrently
    delivered.extend(imp.due(INF))
    assert len(delivered) == len(set(delivered)) == len(accepted)
    assert set(delivered) == set(accepted)
    assert imp.pending == 0 and imp.delivered == len(accepted)


# ----------------------------------------------------------------------------------- from_link


def test_ideal_link_delivers_now_and_consumes_no_randomness():
    rng = np.random.default_rng(41)
    state = rng.bit_generator.state
    imp = Impairment.from_link(Link(), rng)
    assert imp.loss_model is None
    for i in range(1000):
        now = 0.5 + i * 0.01
        assert imp.offer(i, now)
        assert imp.due_timed(now) == [(now, i)]
    assert rng.bit_generator.state == state
    assert (imp.offered, imp.dropped, imp.delivered, imp.pending) == (1000, 0, 1000, 0)


def test_from_link_picks_the_loss_model():
    rng = np.random.default_rng(42)
    imp = Impairment.from_link(Link(latency=0.1, jitter=0.01, loss=0.2), rng)
    assert isinstance(imp.loss_model, Bernoulli) and imp.loss_model.p == 0.2
    assert (imp.latency, imp.jitter) == (0.1, 0.01)
    imp = Impairment.from_link(Link(burst=GEConfig(p_gb=0.1, p_bg=0.5)), rng)
    ge = imp.loss_model
    assert isinstance(ge, GilbertElliott)
    assert (ge.p_gb, ge.p_bg, ge.loss_good, ge.loss_bad) == (0.1, 0.5, 0.0, 1.0)
    # One stream split in two: the loss model draws from one part, the jitter from the other.
    assert ge.rng is not imp.rng and ge.rng is not rng
    with pytest.raises(ValueError):
        Impairment.from_link(Link(loss=0.1, burst=GEConfig(p_gb=0.1, p_bg=0.5)), rng)
    with pytest.raises(TypeError):
        Impairment.from_link({"latency": 0.1}, rng)  # type: ignore[arg-type]


@pytest.mark.parametrize("link", [
    Link(latency=0.03, jitter=0.01),
    Link(latency=0.02, loss=0.3),
    Link(latency=0.01, jitter=0.02, loss=0.2),
    Link(latency=0.0, jitter=0.005, burst=GEConfig(p_gb=0.05, p_bg=0.3, loss_good=0.01,
                                                 loss_bad=0.9)),
    Link(),
])
def test_schedule_is_what_the_queue_delivers(link):
    # The batch simulator's whole-run schedule and the robot's queue, one sample at a time,
    # from the same stream: the same samples lost, the same delivery times.
    sent = np.arange(2000) * 0.01 + 0.002
    want = schedule(link, link_rng(3, 1, 0), sent)
    imp = Impairment.from_link(link, link_rng(3, 1, 0))
    got = np.full(len(sent), np.inf)
    for k, t in enumerate(sent):
        imp.offer(k, t)
    for at, k in imp.due_timed(np.inf):
        got[k] = at
    np.testing.assert_array_equal(got, want)
    assert np.isinf(want).sum() == imp.dropped
