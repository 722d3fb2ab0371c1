"""The metrics of one link (docs/design.md section 5) against answers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.rundata.metrics import link_metrics, settle_time, tail_mask, tolerances

DT = 0.01


def _ticks(n: int) -> np.ndarray:
    return np.arange(n) * DT


def test_settle_time_is_the_first_tick_of_the_last_stretch_within_tolerance():
    t = _ticks(100)
    e = np.zeros((100, 2))
    e[:40, 0] = 0.2  # distance out until tick 39
    e[55, 1] = -0.06  # the angle out once, at tick 55
    assert settle_time(t, e, tolerances("l-phi")) == pytest.approx(t[56])
    e[99, 1] = np.nan  # NaN counts as outside: the last tick is out, so never settled
    assert settle_time(t, e, tolerances("l-phi")) is None
    assert settle_time(t, np.zeros((100, 2)), tolerances("l-l")) == 0.0
    assert settle_time(t[:0], e[:0], tolerances("l-l")) is None


def test_the_angle_tolerance_is_radians_for_l_phi_and_metres_for_l_l():
    assert tolerances("l-phi").tolist() == [0.05, 0.05]
    assert tolerances("l-l").tolist() == [0.05, 0.05]
    t = _ticks(10)
    e = np.zeros((10, 2))
    e[:, 1] = 0.049
    assert settle_time(t, e, tolerances("l-phi")) == 0.0
    e[-1, 1] = 0.051
    assert settle_time(t, e, tolerances("l-phi")) is None


def test_tail_is_the_last_ten_seconds_or_the_second_half():
    t = _ticks(3001)  # 30 s
    assert t[tail_mask(t, 30.0)][0] == pytest.approx(20.0)
    t = _ticks(1001)  # 10 s: the second half
    assert t[tail_mask(t, 10.0)][0] == pytest.approx(5.0)


def test_tail_rms_max_and_final_match_exact_sums():
    rng = np.random.default_rng(3)
    n = 3001
    t = _ticks(n)
    e = rng.normal(size=(n, 2)) * (0.01, 0.002)
    m = link_metrics(t, e, "l-phi", 30.0)
    tail = t >= 20.0 - 1e-9
    for j in range(2):
        exact = math.sqrt(math.fsum(x * x for x in e[tail, j]) / tail.sum())
        assert m["rms_tail"][j] == pytest.approx(exact, rel=1e-14)
        assert m["max_abs"][j] == np.max(np.abs(e[:, j]))
        assert m["final"][j] == e[-1, j]
    assert m["settle_time"] is None or m["settle_time"] >= 0.0
    assert m["est_rms_tail"] is None


def test_a_run_that_stops_early_is_not_settled_and_is_measured_on_what_ran():
    t = _ticks(2001)  # 20 s, diverged at 8 s: the ticks after it are NaN
    e = np.full((2001, 2), 0.001)
    e[:400] = 0.002
    e[800:] = np.nan
    m = link_metrics(t, e, "l-l", 20.0)
    assert m["settle_time"] is None  # its end is unknown
    # The tail (10 .. 20 s) holds no data: it is the second half of what ran (4 .. 8 s).
    assert m["rms_tail"] == pytest.approx([0.001, 0.001], rel=1e-12)
    assert m["max_abs"] == [0.002, 0.002]
    assert m["final"] == [0.001, 0.001]


def test_estimate_errors_that_are_not_finite_are_left_out_of_their_rms():
    t = _ticks(2001)
    e = np.zeros((2001, 2))
    est = np.full((2001, 2), 0.5)
    est[-50:] = np.nan  # the estimator gave up over the last half second
    m = link_metrics(t, e, "l-phi", 20.0, est)
    assert m["est_rms_tail"] == pytest.approx([0.5, 0.5])
    est[:] = np.nan
    assert all(math.isnan(x) for x in link_metrics(t, e, "l-phi", 20.0, est)["est_rms_tail"])


def test_a_strided_view_gives_the_same_numbers_as_a_copy():
    # The batch engine's logs hold a tick's runs side by side; one run's errors are a strided
    # view of them, and its document must not depend on that.
    rng = np.random.default_rng(5)
    logs = rng.normal(size=(4001, 7, 2)) * 0.03
    logs[3000:, 4] = np.nan
    t = _ticks(4001)
    for r in range(7):
        view, copy = logs[:, r], np.ascontiguousarray(logs[:, r])
        assert link_metrics(t, view, "l-phi", 40.0, view) == \
            link_metrics(t, copy, "l-phi", 40.0, copy)
