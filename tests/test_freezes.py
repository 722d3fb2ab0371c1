"""The benchmark's witness of machine stops (``tools/_freezes.py``): which missed slots it
excuses, and the share of a run its windows cover (what chance alone would put in them).

The probes themselves are real processes; one short run checks that they start, report and
stop. The interval arithmetic is checked against hand-computed answers."""

from __future__ import annotations

import time

import pytest
from _freezes import FreezeProbe, at_freezes, covered, merged

DT = 0.01


def test_overlapping_stops_of_two_cpus_count_once_and_apart_ones_stay_apart():
    assert merged([(10.0, 0.02), (10.01, 0.03), (11.0, 0.005)]) == [
        (10.0, pytest.approx(0.04)), (11.0, 0.005)]
    assert merged([(11.0, 0.005), (10.0, 0.02)]) == [(10.0, 0.02), (11.0, 0.005)]
    assert merged([]) == []


def test_a_miss_is_excused_only_within_a_period_of_a_stop():
    epoch, stops = 1000.0, [(1005.0, 0.02)]  # run time 5.00 .. 5.02 s
    events = [(4.995, "r1", 1), (5.01, "r2", 2), (5.029, "r3", 1), (5.05, "r4", 3),
              (4.95, "r5", 1)]
    # inside [5.0 - dt, 5.02 + dt]: r1 (4.995), r2, r3; not r4 (5.05) nor r5 (4.95)
    assert at_freezes(events, stops, epoch, DT) == 1 + 2 + 1
    assert at_freezes(events, [], epoch, DT) == 0


def test_the_windows_share_of_the_run_is_what_chance_would_excuse():
    # two stops of 20 ms in 10 s: windows of 40 ms each -> 0.8 %
    stops = [(102.0, 0.02), (107.0, 0.02)]
    assert covered(stops, 100.0, 110.0, DT) == pytest.approx(0.008)
    # windows that overlap count once; a window past the run's end counts only inside it
    assert covered([(102.0, 0.02), (102.01, 0.02)], 100.0, 110.0, DT) == pytest.approx(0.005)
    assert covered([(109.99, 0.02)], 100.0, 110.0, DT) == pytest.approx(0.002)
    assert covered([], 100.0, 110.0, DT) == 0.0


def test_the_probes_start_report_and_stop():
    with FreezeProbe() as probe:
        time.sleep(0.3)
    assert set(probe.by_cpu) <= set(range(64)) and probe.by_cpu
    assert all(length > 0.003 for _, length in probe.freezes)  # only wake-ups over 3 ms late
    assert probe.freezes == merged(probe.freezes)
