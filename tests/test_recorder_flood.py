"""A flood on one robot's key at the fastest rate a client can send (short: a few seconds,
loopback only), beside a live three-robot chain and its recorder: the other robots' recordings
stay whole, the flooding robot's key is rate-limited, and ``swarm analyze`` notes the flood
and every hole in every robot's recorded ticks (``tools/bench_flood.py`` runs it for 15 s)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from _flood import run_flood, shares

from swarm.analysis.analyze import analyze
from swarm.record.reader import read_run

# Alone on the machine (tools/test runs it after the others): a flood of 10^5 payloads a
# second, and the recorder's share of the other robots' ticks under it.
pytestmark = [pytest.mark.serial, pytest.mark.slow]

FLOOD_S = 4.0
# The other robots' recorded share: all of it without the flood; under it 99.2-99.8 % on a
# two-core machine at load 5-8 and 97-98.5 % with two CPU-bound processes beside it as well
# (the router and the recorder's Zenoh threads starved by the flooder: single-tick holes
# shared by every robot), 44-46 % before each robot had its own queue. The bound tells the
# design from the shared queue with room for a busy machine.
SHARE = 0.9


def _holes(seq: np.ndarray) -> int:
    s = np.unique(seq)
    return int(np.count_nonzero(np.diff(s) > 1))


def test_a_flood_on_one_robots_key_leaves_the_others_recorded_and_is_noted(tmp_path):
    flood = run_flood(tmp_path, FLOOD_S)
    assert set(flood.codes.values()) == {0}, (flood.codes, flood.logs["recorder"][-2000:])
    rate = flood.sent / FLOOD_S
    run = read_run(flood.path)
    got = shares(run)
    print(f"flood: {flood.sent} payloads in {FLOOD_S:g} s ({rate:.0f} a second); recorded "
          f"shares {got}")
    assert rate >= 10_000  # a flood: a hundred times the robot's own rate at least
    for rid in ("r1", "r3"):
        assert min(got[rid].values()) >= SHARE, got
    assert got["r2"]["telemetry"] >= SHARE, got  # the flood is on r2's state key only
    limited = [e for e in run.events if e["event"] == "limited" and e["robot"] == "r2"]
    assert limited and not any(e["robot"] != "r2" for e in run.events
                               if e["event"] == "limited")
    notes = analyze(flood.path).notes
    assert any(n.startswith("the recorder rate-limited r2:") for n in notes), notes
    # Every hole of every robot's recorded ticks is in a note, counted.
    for kind, table in (("states", run.states), ("telemetry", run.telemetry)):
        for rid, rows in table.items():
            n = _holes(rows.seq)
            found = [m for note in notes if (m := re.match(
                rf"{rid}'s recorded {kind} have (\d+) holes?:", note))]
            assert (int(found[0].group(1)) if found else 0) == n, (rid, kind, n, notes)
